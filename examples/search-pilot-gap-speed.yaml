# Pilot grid (docs/results/search/README.md, "Choosing a second space"): ESPP-APF on the
# paper's scene (harness), the gap when the cut-in starts over [0, 40] m and the ego's
# speed over [15, 40] m/s, each cut into 12 equal cells and run at the cells' centres
# (144 runs; none of them is a point of the 40 x 40 grid of the space). The pilots of
# the three candidate spaces decide, by the criterion stated in the README before they
# ran, which space the boundary search is measured on.
name: search-pilot-gap-speed
planners: [espp_apf]
seed: 0
sampling:
  method: grid
scenario:
  backend: harness
  ego_speed_mps: [16.0416666667, 18.125, 20.2083333333, 22.2916666667, 24.375, 26.4583333333, 28.5416666667, 30.625, 32.7083333333, 34.7916666667, 36.875, 38.9583333333]
  gap_m: [1.6666666667, 5.0, 8.3333333333, 11.6666666667, 15.0, 18.3333333333, 21.6666666667, 25.0, 28.3333333333, 31.6666666667, 35.0, 38.3333333333]
traces: none
