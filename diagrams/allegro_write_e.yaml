# The Allegro right hand writes the letter "e" (LASA heee, paper Sec. IV-C, Fig. 12) with a real
# pen: a free 15 g body held by the thumb, index and middle fingertip pads (hydroelastic contact,
# friction 1.0) under an object-level impedance from the letter's Q_t
# (robots/allegro/systems.ObjectImpedanceController), pushed in a stiff and a compliant section:
#   cewrite simulate allegro_write_e --out runs/allegro_e/
# The virtual-pen replay (the pen a point of the fingertips' frame, the decoded joints replayed
# by a PD loop, no contact; CPU real-time factor ~2-4 against ~0.5) is the same scenario with
# --set robot.pen=virtual (VIRTUAL_REPLAY in robots/allegro/config.py also drops the pushes).
# The heee cost is encoded now (about 1-2 s) unless 'letter: {artifact: ...}' names a file, and
# decoded now by Algorithm 2 (about 7 s) unless 'robot.trajectory' names a 'cewrite decode'
# file. Paths are relative to this file. Measured: reports/allegro_physical.md.
letter:
  shape: heee
  precision: local-diagonal  # the paper's model, as its Figs. 11-12 and reports/allegro_*.md
# settle at the grasp, write in the demonstrations' own duration (999 x 5.1 ms), hold.
timing: {settle_s: 0.2, writing_s: 5.096326215253539, hold_s: 0.2}
random_seed: 0            # the encoding's and the decoding's seed
# 2 ms steps (the controller runs at the plant's step): the same slip, contour and forces as 1 ms
# over the in-band push study at twice the speed (reports/allegro_physical.md, "Plant step").
plant_config: {time_step: 0.002, contact_model: hydroelastic_with_fallback, discrete_contact_approximation: lagged}
log_period_s: 0.004       # a multiple of the plant's step
# 25 frames a second, as allegro_write_e_real: a software renderer (headless Chromium) draws every
# frame of it in ~53 s, of a 50 fps one ~100 s (reports/allegro_recording.json)
recording: {enabled: true, publish_period_s: 0.04}
# The same 0.3 N push along the letter's normal on the pen's tip in a stiff (K_n ~ 1400 N/m,
# t = 2.0 s) and a compliant (K_n ~ 210 N/m, t = 3.0 s) section.
perturbations:
  - {window: [1.95, 2.05], direction: normal, magnitude_N: 0.3}
  - {window: [2.95, 3.05], direction: normal, magnitude_N: 0.3}
robot: !AllegroRobot
  pen: physical           # physical (a pen body held by contact) | virtual (a point of the fingertips' frame, PD replay)
  trajectory: ""          # e.g. ../runs/e_allegro.npz (from 'cewrite decode')
  samples: 15             # CEM samples per iteration (paper: N = 15)
  iterations: 1000        # CEM iterations (paper: 1000)
  letter_height_m: 0.02   # the letter is 20 mm high (16 mm wide)
  effort_limit: 0.7       # N m, the Allegro's joint torque limit
  # physical pen
  pen_radius_m: 0.004     # the grasp is made for a 4 mm barrel
  pen_force_N: 0.7        # N, the paper's reaction the grasp is balanced for (feedforward)
  pen_force_band_N: [0.35, 1.05]
  squeeze_N: 1.5          # N, internal squeeze per pad
  friction_design: 0.8    # the squeeze keeps the commanded pad forces inside this cone (the pads' mu is 1.0)
  friction_target: 0.5    # where the equal squeeze's pad forces leave this cone, the internal force is re-chosen (an SOCP)
  friction_limit: 0.9     # beyond this cone the impedance's task wrench is scaled down (saturates)
  control_cost_R: 1.0     # 1/N^2, Riccati on Q_t: K_t 127-6766 N/m (median 474)
  # virtual pen
  kp: 400.0               # 1/s^2, inverse-dynamics PD (mass-matrix scaled)
  kd: 40.0                # 1/s
