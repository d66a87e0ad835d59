# The reduced compute-to-error measurement of sweeps/budget-curves.yaml (one seed, the two
# smallest GAIL/AIRL budgets; about 4 minutes on one core):
#   ioc-bench sweep sweeps/budget-curves-reduced.yaml --store results/budgets-reduced.sqlite --workers 1
#   ioc-bench report --store results/budgets-reduced.sqlite --out reports/budgets-reduced
name: budget-curves-reduced
tasks: [lq-linear-clean, lq-linear-noisy]
methods:
  - kkt-ml
  - kkt-relaxed
  - name: bc
    budgets: {n_epochs: [100, 400]}
  - name: gail
    budgets: {total_timesteps: [10000, 30000]}
  - name: airl
    budgets: {total_timesteps: [10000, 30000]}
seeds: 1
time_limit: 900
