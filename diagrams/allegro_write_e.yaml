# The Allegro right hand writes the letter "e" (LASA heee) with a thumb-index-middle grasp of a
# virtual pen (paper Sec. IV-C, Fig. 12):
#   cewrite simulate allegro_write_e --out runs/allegro_e/
# The heee cost is encoded now (about 1-2 s) unless 'letter: {artifact: ...}' names a file, and
# decoded now by Algorithm 2 (about 7 s) unless 'robot.trajectory' names a 'cewrite decode'
# file. Paths are relative to this file.
letter:
  shape: heee
  precision: local-diagonal  # the paper's model, as its Figs. 11-12 and reports/allegro_*.md
# settle at the grasp, write in the demonstrations' own duration (999 x 5.1 ms), hold.
timing: {settle_s: 0.2, writing_s: 5.096326215253539, hold_s: 0.2}
random_seed: 0            # the encoding's and the decoding's seed
plant_config: {time_step: 0.001, contact_model: point, discrete_contact_approximation: lagged}
recording: {enabled: true, publish_period_s: 0.02}
robot: !AllegroRobot
  pen: virtual            # virtual (the pen a point of the fingertips' frame) | physical: see allegro_write_e_physical
  trajectory: ""          # e.g. ../runs/e_allegro.npz (from 'cewrite decode')
  samples: 15             # CEM samples per iteration (paper: N = 15)
  iterations: 1000        # CEM iterations (paper: 1000)
  letter_height_m: 0.02   # the letter is 20 mm high (16 mm wide)
  kp: 400.0               # 1/s^2, inverse-dynamics PD (mass-matrix scaled)
  kd: 40.0                # 1/s
  effort_limit: 0.7       # N m, the Allegro's joint torque limit
