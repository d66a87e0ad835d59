# Compute-to-error curves on the linear ConstrainedLQ-v0 tasks (P2 §6.1, one demonstration
# per run): the P2-19 input error of every method against the env steps and the CPU seconds
# of its fit, with budget series for the learners whose compute is a setting.  GAIL and AIRL
# dominate the cost (about 0.75 CPU ms per env step: some 1.2 CPU hours in all).
#   ioc-bench sweep sweeps/budget-curves.yaml --store results/budgets.sqlite --workers 2
#   ioc-bench report --store results/budgets.sqlite --out reports/budgets   # "Compute to error"
# The reduced version measured on the shared development machine:
# sweeps/budget-curves-reduced.yaml.
name: budget-curves
tasks: [lq-linear-clean, lq-linear-noisy]
methods:
  - kkt-ml                    # the reference errors (P2 Methods 1 and 2)
  - kkt-relaxed
  - feature-matching
  - name: maxent-sampled
    budgets: {n_samples: [50, 200, 800]}
  - name: guided-cost
    budgets: {n_iterations: [10, 40, 160]}
  - name: bc
    budgets: {n_epochs: [100, 400, 1600]}
  - name: dagger
    budgets: {rounds: [2, 5, 10]}
  - name: gail
    budgets: {total_timesteps: [10000, 30000, 100000, 300000]}
  - name: airl
    budgets: {total_timesteps: [10000, 30000, 100000, 300000]}
seeds: 3
time_limit: 3600
