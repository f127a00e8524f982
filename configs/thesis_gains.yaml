# Table 3.1, coupled, N = 30 particles, kf = 100 steps: the thesis's final gains.
# `quadswarm simulate configs/thesis_gains.yaml` flies them through the coupled
# unit-step and sine tests and prints the cost (3.3) breakdown.
kind: simulate
gains:
  k_z: 139.8
  k_phi: 16.09
  k_theta: 18.91
  k_psi: 15.15
  c_z: 2.84
  c_phi: 2.35
  c_theta: 2.42
  c_psi: 2.20
signals:
  mode: coupled
simulation:
  dt: 0.001
  t_f: 10.0
  integrator: rk4
controller:
  kind: smc   # the thesis's (2.6), law: sgn (the default); pid: PID per channel
cost:
  kind: full
