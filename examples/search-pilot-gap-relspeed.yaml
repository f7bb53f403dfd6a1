# Pilot grid (docs/results/search/README.md, "Choosing a second space"): ESPP-APF on the
# paper's scene (harness), the gap when the cut-in starts over [0, 40] m and the
# cutter's speed relative to the ego over [-10, 5] m/s, each cut into 12 equal cells and
# run at the cells' centres (144 runs; none of them is a point of the 40 x 40 grid of
# the space). The pilots of the three candidate spaces decide, by the criterion stated
# in the README before they ran, which space the boundary search is measured on.
name: search-pilot-gap-relspeed
planners: [espp_apf]
seed: 0
sampling:
  method: grid
scenario:
  backend: harness
  cutter_rel_speed_mps: [-9.375, -8.125, -6.875, -5.625, -4.375, -3.125, -1.875, -0.625, 0.625, 1.875, 3.125, 4.375]
  gap_m: [1.6666666667, 5.0, 8.3333333333, 11.6666666667, 15.0, 18.3333333333, 21.6666666667, 25.0, 28.3333333333, 31.6666666667, 35.0, 38.3333333333]
traces: none
