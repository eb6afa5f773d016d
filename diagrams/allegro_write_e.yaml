# The Allegro right hand writes the letter "e" (LASA heee) with a thumb-index-middle grasp of a
# virtual pen (paper Sec. IV-C, Fig. 12). Run:
#   cewrite simulate diagrams/allegro_write_e.yaml --out runs/allegro_e/
# Without 'cost' the heee cost is encoded now (about 5-20 s); without 'trajectory' it is
# decoded now by Algorithm 2 on these settings. Paths are relative to this file.
robot: allegro
cost: ""            # e.g. ../runs/e.npz (from 'cewrite encode --shape heee')
trajectory: ""      # e.g. ../runs/e_allegro.npz (from 'cewrite decode')
seed: 0
samples: 15         # CEM samples per iteration (paper: N = 15)
iterations: 1000    # CEM iterations (paper: 1000)
letter_height: 0.02 # m: the letter is 20 mm high (16 mm wide)
time_step: 0.001    # s, discrete MultibodyPlant
kp: 400.0           # 1/s^2, inverse-dynamics PD (mass-matrix scaled)
kd: 40.0            # 1/s
effort_limit: 0.7   # N m, the Allegro's joint torque limit
start_time: 0.2     # s at the grasp before the letter
settle_time: 0.2    # s after it
record: true        # recording.html (Meshcat)
ink_period: 0.02    # s between ink dots
