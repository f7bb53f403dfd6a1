# The paper's scene (Lin, Javanmardi, Tsukada, Sec. VI and Table III): the four
# planners at ego speeds 20, 25, 30 and 35 m/s, everything else at its default
# (cutter 2 m/s faster, one body length ahead, 2 m/s lateral, then full braking
# at the friction limit; mu 0.75; sedan), on the plain-Python harness. 16 runs.
name: paper
planners: [cpf_cs, apf_fb, apf_no_lr, espp_apf]
seed: 0
sampling:
  method: grid
scenario:
  backend: harness
  ego_speed_mps: [20.0, 25.0, 30.0, 35.0]
# every run keeps its trace (16 small files; the paper-table plots read them)
traces: all
