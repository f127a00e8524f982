# Fig 4.4 with the thesis's own swarm parameters, run as they are: cs = 30,
# cm = 0.5, ka = M/4 (= 1 here; ka left null), dl = ds = 0.2 M/N (= 0.2),
# de = 3, K = [2, 2, 2]. What happens, and the smallest change that makes it
# work: docs/reproduction.md, "The thesis's swarm parameters".
kind: swarm
agents:
  model: quadcopter
  positions: [[25, 20, 0], [15, 20, 0], [20, 25, 0], [20, 15, 0]]
nodes:
  fixed: [[2, 2, 5], [-2, 2, 5], [2, -2, 5], [-2, -2, 5]]
apf: {de: 3.0, cs: 30.0, cm: 0.5}
control: {K: [2, 2, 2], boundary_layer: 0.5}
simulation: {dt: 0.001, t_f: 60}
output: {every: 50, figure: "4.4", path: results/thesis_params_formation.h5}
