# Boundary search (docs/search.md): where ESPP-APF collides on the paper's scene
# (harness), over the gap when the cut-in starts in [0, 40] m and the ego's speed in
# [15, 40] m/s, with a quarter of the 1600 runs of the dense grid it is measured against
# (examples/search-grid-gap-speed.yaml, docs/results/search/README.md): a Latin
# hypercube of 40 runs first, then 18 rounds of 20 runs where the classifier is least
# certain.
name: search-boundary-gap-speed
planners: [espp_apf]
seed: 0
sampling:
  method: lhs
  n: 40
scenario:
  backend: harness
  ego_speed_mps: {dist: uniform, low: 15.0, high: 40.0}
  gap_m: {dist: uniform, low: 0.0, high: 40.0}
search:
  method: boundary
  outcome: collision
  budget_runs: 400
  round_runs: 20
traces: none
