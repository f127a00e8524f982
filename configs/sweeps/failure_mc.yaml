# Monte-Carlo study of the failure scenario (Figs 4.6/4.7): per seed, which agent fails
# and when (uniform in 10-50 s) are drawn; 50 seeds. The thesis's role checks of
# failure.yaml assume Agent 1 fails at 30 s, so they are replaced by checks that hold
# whoever fails: both nodes re-taken, no collision, re-formed within 40 s.
name: failure_mc
base: ../failure.yaml
set:
  simulation.t_f: 100.0
  expect: {nodes_occupied: 2, collisions_max: 0, min_separation_gt: 1.0,
           reform_time_max: 40.0, stuck_agents_max: 0}
draw:
  events.failures: [{agent: {integers: [0, 4]}, time: {uniform: [10.0, 50.0]}}]
seeds: 50
