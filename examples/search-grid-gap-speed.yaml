# The dense grid of the second boundary comparison (docs/results/search/README.md):
# ESPP-APF on the paper's scene (harness), the gap (ego front to cutter rear when the
# cut-in starts) over [0, 40] m and the ego's speed over [15, 40] m/s, each cut into 40
# equal cells and run at the cells' centres (1600 runs, each standing for 1/1600 of the
# area). The space was chosen from three candidates by pilot grids
# (examples/search-pilot-*.yaml) with the criterion stated in the README.
name: search-grid-gap-speed
planners: [espp_apf]
seed: 0
sampling:
  method: grid
scenario:
  backend: harness
  ego_speed_mps: [15.3125, 15.9375, 16.5625, 17.1875, 17.8125, 18.4375, 19.0625, 19.6875, 20.3125, 20.9375, 21.5625, 22.1875, 22.8125, 23.4375, 24.0625, 24.6875, 25.3125, 25.9375, 26.5625, 27.1875, 27.8125, 28.4375, 29.0625, 29.6875, 30.3125, 30.9375, 31.5625, 32.1875, 32.8125, 33.4375, 34.0625, 34.6875, 35.3125, 35.9375, 36.5625, 37.1875, 37.8125, 38.4375, 39.0625, 39.6875]
  gap_m: [0.5, 1.5, 2.5, 3.5, 4.5, 5.5, 6.5, 7.5, 8.5, 9.5, 10.5, 11.5, 12.5, 13.5, 14.5, 15.5, 16.5, 17.5, 18.5, 19.5, 20.5, 21.5, 22.5, 23.5, 24.5, 25.5, 26.5, 27.5, 28.5, 29.5, 30.5, 31.5, 32.5, 33.5, 34.5, 35.5, 36.5, 37.5, 38.5, 39.5]
traces: none
