# Every registered estimator on the six ConstrainedLQ-v0 tasks of P2 §6 (linear and
# nonlinear system, noise-free and sigma_u = sigma_0 = 0.01, and noise-free data of the
# misspecified receding-horizon demonstrator; one demonstration per run).
#   ioc-bench sweep sweeps/constrained-lq.yaml --store results/lq.sqlite --workers 2
#   ioc-bench table --store results/lq.sqlite
name: constrained-lq
tasks: [lq-linear-clean, lq-linear-noisy, lq-nonlinear-clean, lq-nonlinear-noisy,
        lq-linear-misspecified, lq-nonlinear-misspecified]
methods: all          # estimators that do not support a task are skipped for it
seeds: 10
time_limit: 300       # seconds per run; slower runs are recorded as "timeout"
