# Monte-Carlo study of packet loss on the lossy_comm scenario (Fig 4.12 with 100 ms
# latency): Bernoulli loss rates 0 to 50 %, 10 seeds each (the seed draws the losses;
# the starts are lossy_comm's). The expectations are lossy_comm's.
name: loss_mc
base: ../lossy_comm.yaml
grid:
  communication.loss.rate: [0.0, 0.1, 0.2, 0.3, 0.4, 0.5]
seeds: 10
