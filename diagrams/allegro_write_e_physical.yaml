# The Allegro right hand writes the letter "e" (LASA heee) with a real pen: a free 15 g body held
# by the thumb, index and middle fingertip pads (hydroelastic contact, friction 1.0) under an
# object-level impedance from the letter's Q_t (robots/allegro/systems.ObjectImpedanceController):
#   cewrite simulate allegro_write_e_physical --out runs/allegro_e_physical/
# The same decoding as allegro_write_e (the virtual pen), so the two can be compared side by side.
# Measured (reports/allegro_physical.md): the whole e is written with both pushes; under random
# pushes (sigma 0.3 N) 5 of 10 seeds lose the pen at 2.7-3.5 s and stop with the simulated time.
letter:
  shape: heee
  precision: local-diagonal  # the paper's model, as its Figs. 11-12 and reports/allegro_*.md
timing: {settle_s: 0.2, writing_s: 5.096326215253539, hold_s: 0.2}
random_seed: 0
plant_config: {time_step: 0.001, contact_model: hydroelastic_with_fallback, discrete_contact_approximation: lagged}
recording: {enabled: true, publish_period_s: 0.02}
# The same 0.3 N push along the letter's normal in a compliant (K_n ~ 210 N/m, t = 3.0 s) and a
# stiff (K_n ~ 1400 N/m, t = 2.0 s) section.
perturbations:
  - {window: [1.95, 2.05], direction: normal, magnitude_N: 0.3}
  - {window: [2.95, 3.05], direction: normal, magnitude_N: 0.3}
robot: !AllegroRobot
  trajectory: ""
  pen: physical           # physical | virtual
  pen_radius_m: 0.004     # the grasp is made for a 4 mm barrel
  pen_force_N: 0.7        # N, the paper's reaction the grasp is balanced for (feedforward)
  pen_force_band_N: [0.35, 1.05]
  squeeze_N: 1.5          # N, internal squeeze per pad
  friction_design: 0.8    # commanded pad forces stay inside this cone (the pads' mu is 1.0)
  control_cost_R: 1.0     # 1/N^2, Riccati on Q_t: K_t 127-6766 N/m (median 474)
  effort_limit: 0.7
