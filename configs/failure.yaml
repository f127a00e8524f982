# Figs 4.6 and 4.7: four quadcopters, two fixed nodes. At t = 30 s Agent 1
# (index 0, the first row of positions) fails: it is sent out in -z and leaves
# the swarm (the others no longer feel it). The thesis's account, asserted in
# expect: Agent 3 moves to the vacant node, Agent 4 finds a new equilibrium in
# the swarm, Agent 2 stays where it is.
# Indices in this file (events, expect) are 0-based: index i is Agent i + 1.
kind: swarm
agents:
  model: quadcopter
  # The thesis starts Agent 3 at (0, 5, 0). With exact mirror symmetry in y,
  # Agents 3 and 4 are pulled equally towards the vacant node and both stop in
  # a symmetric saddle short of it. Agent 3 starts 0.1 m towards that node
  # (x = 0.1): it arrives first and takes it; Agent 4 settles beside Agent 2.
  positions: [[5, 0, 0], [-5, 0, 0], [0.1, 5, 0], [0, -5, 0]]
nodes:
  fixed: [[3, 0, 5], [-3, 0, 5]]
apf: {de: 3.0, cs: 3.0, cm: 1.0, ka: 0.5, ds: 0.5}
control: {K: [2, 2, 2], boundary_layer: 0.5}
events:
  failures: [{agent: 0, time: 30.0}]
  fail_speed: 1.0
simulation: {dt: 0.001, t_f: 60}
output: {every: 50, figure: "4.6"}
metrics: {occupancy_radius: 0.75}
expect:
  nodes_occupied: 2
  min_separation_gt: 1.5
  collisions_max: 0
  node_taken_by: [{node: 0, agent: 2}]                         # Agent 3 takes Agent 1's node
  agent_stays: [{agent: 1, after: 30.0, within: 0.5}]          # Agent 2 stays
  agent_resettles: [{agent: 3, after: 30.0, moves_more_than: 1.0}]  # Agent 4: new equilibrium
