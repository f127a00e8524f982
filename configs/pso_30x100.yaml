# Thesis Table 3.1: PSO with N = 30 particles, kf = 100 steps, coupled responses, cost (3.3).
kind: tune
optimizer: pso
pso:
  particles: 30
  steps: 100
  r_mode: particle
seed: 0
signals:
  mode: coupled
cost:
  kind: full
simulation:
  dt: 0.001
  t_f: 10.0
  integrator: rk4
controller:
  kind: smc   # the thesis's (2.6), law: sgn (the default); pid: PID per channel
