# Figs 4.6/4.7 with the thesis's own swarm parameters, run as they are: cs = 30,
# cm = 0.5, ka = M/4 (= 0.5 here; ka left null), dl = ds = 0.2 M/N (= 0.1),
# de = 3, K = [2, 2, 2]; the thesis's starts and Agent 1 (index 0) failing at
# t = 30 s. What happens: docs/reproduction.md, "The thesis's swarm parameters".
kind: swarm
agents:
  model: quadcopter
  positions: [[5, 0, 0], [-5, 0, 0], [0, 5, 0], [0, -5, 0]]
nodes:
  fixed: [[3, 0, 5], [-3, 0, 5]]
apf: {de: 3.0, cs: 30.0, cm: 0.5}
control: {K: [2, 2, 2], boundary_layer: 0.5}
events:
  failures: [{agent: 0, time: 30.0}]
  fail_speed: 1.0
simulation: {dt: 0.001, t_f: 60}
output: {every: 50, figure: "4.6", path: results/thesis_params_failure.h5}
metrics: {occupancy_radius: 0.75}
