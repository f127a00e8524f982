# Fig 4.4 through a field of obstacles: the four quadcopters of formation.yaml
# (same starts, nodes, APF and law) fly to the four nodes (+-2, +-2, 5) past three
# pillars (vertical cylinders) and a sphere, each placed on the path one agent
# takes without obstacles (there it would hit all four: docs/reproduction.md).
# Each repels within rho0 = 4 m of its surface, U = 0.5 eta (1/rho - 1/rho0)^2
# (docs/model.md section 5). None sits on the swarm's mirror line x = y, where a
# symmetric push could hold an agent in a local minimum; metrics.stuck_* and
# expect.stuck_agents_max check that nobody is trapped.
kind: swarm
agents:
  model: quadcopter
  positions: [[25, 20, 0], [15, 20, 0], [20, 25, 0], [20, 15, 0]]
nodes:
  fixed: [[2, 2, 5], [-2, 2, 5], [2, -2, 5], [-2, -2, 5]]
apf: {de: 3.0, cs: 3.0, cm: 1.0, ka: 0.5}
control: {K: [2, 2, 2], boundary_layer: 0.5}
obstacles:
  - {kind: cylinder, center: [12.9, 8.5], radius: 0.8, eta: 6.0, rho0: 4.0}
  - {kind: cylinder, center: [5.3, 8.6], radius: 0.8, eta: 6.0, rho0: 4.0}
  - {kind: cylinder, center: [9.1, 12.6], radius: 0.6, eta: 6.0, rho0: 4.0}
  - {kind: sphere, center: [5.6, 2.0, 4.5], radius: 0.8, eta: 6.0, rho0: 4.0}
simulation: {dt: 0.001, t_f: 60}
output: {every: 50}
expect:
  nodes_occupied: 4
  min_separation_gt: 1.5
  collisions_max: 0
  obstacle_collisions_max: 0
  min_obstacle_clearance_gt: 0.0
  stuck_agents_max: 0
  settled: true
