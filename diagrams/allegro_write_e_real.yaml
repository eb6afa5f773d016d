# allegro_write_e with what a real Allegro senses and a hand that is not its controller's model
# (issue 20; allegro_write_e, the ideal sensing on the nominal hand, is its control):
#   cewrite simulate allegro_write_e_real --out runs/allegro_e_real/
#   cewrite sweep allegro_real_monte_carlo --out runs/allegro_real_mc     # 30 seeds, in-band pushes
# - the status period is the plant's step, 4 ms (250 Hz: a real Allegro reports at ~333 Hz);
# - encoders with noise and the hand's 333.3 deg / 65536 step; the controller differentiates and
#   low-passes them itself (the hand reports positions only);
# - each motor gives +-20 % of its command, each joint has 5-20 mN m of Coulomb friction;
# - a pen tracker at 30 Hz, 0.7 mm noise, 30-60 ms latency, 10 % of frames lost, time-stamped: the
#   controller fuses each frame at its capture time;
# - per run (from random_seed): pad friction 0.5-1.0, pad modulus /3 to x3, pen 10-25 g,
#   radius 4 +- 0.5 mm, the pen 0.2-1 mm up its axis from where the controller believes it is;
#   the controller keeps the nominal values and designs its cones for the low end of friction.
# Paths are relative to this file. Measured: reports/allegro_real.md.
letter:
  shape: heee
  precision: local-diagonal
timing: {settle_s: 0.2, writing_s: 5.096326215253539, hold_s: 0.2}
random_seed: 0            # the encoding's and decoding's seed, and the simulated hand's draws and noise
plant_config: {time_step: 0.004, contact_model: hydroelastic_with_fallback, discrete_contact_approximation: lagged}
log_period_s: 0.008       # a multiple of the plant's step (logging the controller at every step costs a second command evaluation)
recording: {enabled: true, publish_period_s: 0.04}
perturbations:
  - {window: [1.95, 2.05], direction: normal, magnitude_N: 0.3}
  - {window: [2.95, 3.05], direction: normal, magnitude_N: 0.3}
robot: !AllegroRobot
  pen: physical
  trajectory: ""
  samples: 15
  iterations: 1000
  letter_height_m: 0.02
  effort_limit: 0.7
  pen_radius_m: 0.004     # nominal: the controller's pen
  pen_force_N: 0.7
  pen_force_band_N: [0.35, 1.05]
  squeeze_N: 1.5
  friction_design: 0.4    # the cones are designed for the low end of the pads' friction (0.5)
  friction_target: 0.3
  friction_limit: 0.45
  control_cost_R: 1.0
  # what a real Allegro senses
  encoder_noise_rad: 5.0e-5
  encoder_resolution_rad: 8.9e-5
  velocity_filter_hz: 40.0
  camera_rate_hz: 30.0
  camera_noise_m: 7.0e-4
  camera_latency_s: [0.03, 0.06]
  camera_dropout: 0.1
  camera_time_constant_s: 0.1
  # a hand that is not its model (drawn per run from random_seed)
  torque_gain_error: 0.2
  joint_friction_Nm: [0.005, 0.02]
  pad_friction: [0.5, 1.0]
  pad_modulus_factor: [0.3333333333333333, 3.0]
  pen_mass_kg: [0.010, 0.025]
  pen_radius_error_m: [-0.0005, 0.0005]
  pen_spawn_offset_m: [0.0002, 0.001]
