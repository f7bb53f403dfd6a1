# Pilot grid of the first space (docs/results/search/README.md, "Choosing a second
# space"): ESPP-APF on the paper's scene (harness), the road friction mu over [0.3, 1.2]
# and the ego's speed over [15, 40] m/s, each cut into 12 equal cells and run at the
# cells' centres (144 runs). Not a candidate: it shows what a pilot of 12 x 12 counts on
# the space whose 40 x 40 grid has 2.19 % isolated flips, to read the candidates' counts.
name: search-pilot-mu-speed
planners: [espp_apf]
seed: 0
sampling:
  method: grid
scenario:
  backend: harness
  mu: [0.3375, 0.4125, 0.4875, 0.5625, 0.6375, 0.7125, 0.7875, 0.8625, 0.9375, 1.0125, 1.0875, 1.1625]
  ego_speed_mps: [16.0416666667, 18.125, 20.2083333333, 22.2916666667, 24.375, 26.4583333333, 28.5416666667, 30.625, 32.7083333333, 34.7916666667, 36.875, 38.9583333333]
traces: none
