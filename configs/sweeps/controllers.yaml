# The thesis's SMC (2.6) against a PID with the same inversion and feed-forward
# (docs/model.md section 2), each tuned by the thesis's PSO (N = 30, kf = 100: 3060
# cost evaluations) on its final problem (configs/pso_30x100.yaml: coupled tests,
# cost (3.3), dt = 1 ms, t_f = 10 s), each in its own default search box, 10 seeds:
# 20 tune runs.
# Compare them with: quadswarm compare results/sweeps/controllers --baseline smc
name: controllers
base: ../pso_30x100.yaml
grid:
  controller.kind: [smc, pid]
seeds: 10
