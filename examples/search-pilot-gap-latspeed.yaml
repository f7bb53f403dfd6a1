# Pilot grid (docs/results/search/README.md, "Choosing a second space"): ESPP-APF on the
# paper's scene (harness), the gap when the cut-in starts over [0, 40] m and the
# cutter's peak lateral speed over [0.5, 3] m/s (UN R157's range), each cut into 12
# equal cells and run at the cells' centres (144 runs; none of them is a point of the 40
# x 40 grid of the space). The pilots of the three candidate spaces decide, by the
# criterion stated in the README before they ran, which space the boundary search is
# measured on.
name: search-pilot-gap-latspeed
planners: [espp_apf]
seed: 0
sampling:
  method: grid
scenario:
  backend: harness
  gap_m: [1.6666666667, 5.0, 8.3333333333, 11.6666666667, 15.0, 18.3333333333, 21.6666666667, 25.0, 28.3333333333, 31.6666666667, 35.0, 38.3333333333]
  lat_speed_mps: [0.6041666667, 0.8125, 1.0208333333, 1.2291666667, 1.4375, 1.6458333333, 1.8541666667, 2.0625, 2.2708333333, 2.4791666667, 2.6875, 2.8958333333]
traces: none
