# A traffic-level study of aggressive cut-ins in SUMO: Latin hypercube over the
# public ranges cited beside each parameter, the four planners on every sampled scenario
# (common random numbers: each planner meets the same cut-in with the same seed).
#
# Size: n = 1000 scenarios x 4 planners = 4000 runs; measured at 277 runs per
# minute on 2 workers, 14.5 minutes (docs/results/traffic-study/README.md).
# Change sampling.n to resize the study. Under Latin hypercube every scenario depends
# on n (each of the n strata holds one), so another n gives other scenarios; to grow a
# study in place, with a larger n keeping the smaller one's scenarios, run ids and seeds
# as its first ones, use the nested sampler `sampling: {method: sobol, n: ...}`.
name: traffic-study
planners: [cpf_cs, apf_fb, apf_no_lr, espp_apf]
seed: 2024
sampling:
  method: lhs
  n: 1000
scenario:
  backend: sumo
  network: paper
  cutin: scripted           # the exact, parameterised cut-in profile
  # ego speed: the paper's 20-35 m/s
  ego_speed_mps: {dist: uniform, low: 20.0, high: 35.0}
  # peak lateral speed of the cutter: UN R157 / OSC-ALKS cut-in, 0.5-3.0 m/s
  lat_speed_mps: {dist: uniform, low: 0.5, high: 3.0}
  # ego front to cutter rear: from 2 m to two sedan lengths (2 x 4.8 m);
  # naturalistic accepted gaps are mostly under 10 m (Waymo Open Motion study)
  gap_m: {dist: uniform, low: 2.0, high: 9.6}
  # cutter braking once in the ego lane: up to 0.8 g, the dry-asphalt friction
  # limit (7.85 m/s^2); R157's careful driver brakes at 7.59 m/s^2
  cutter_decel_mps2: {dist: uniform, low: 2.0, high: 7.8}
  # road friction: wet (0.45-0.55) to dry (0.7-0.8) asphalt
  mu: {dist: uniform, low: 0.45, high: 0.8}
  # background traffic per travel lane, free flow to dense
  traffic_vph: {dist: uniform, low: 0.0, high: 1800.0}
  # all five ego vehicle classes (the paper's CarSim classes)
  vehicle: [sedan, suv, van, pickup, truck]
traces: failures
time_limit_s: 600
