# LQR impedance with a Kalman state observer (the "LQG" scenario): the letter and pushes of kuka_write_G, the controller on what an iiwa-class arm
# measures. Joint encoders (positions only: 2e-5 rad noise, a 20-bit step), a wrist force/torque
# sensor at the pen mount (0.05 N noise, a per-run bias of 0.05 N per axis, 100 Hz low-pass);
# the impedance acts on a joint-space Kalman filter (state q, v and a disturbance acceleration,
# predicting with the arm's dynamics, 25 Hz) and the pen-force regulator on the wrist sensor.
# Controller, sensors, filter and plant at 500 Hz: the same tracking as a 1 kHz controller, and
# the same tracking, contact and push response as a 1 kHz plant (reports/kuka_lqg.md, "Plant time
# step"), at less CPU. Set plant_config.time_step=0.001 for a 1 ms actuation delay.
#   cewrite simulate kuka_write_G_lqg --out runs/kuka_G_lqg/
letter:
  shape: GShape
  precision: local-diagonal  # the paper's model: this scenario reproduces its Figs. 13-14
timing: {settle_s: 0.5, writing_s: 10.0, hold_s: 0.5}
random_seed: 0
plant_config: {time_step: 0.002, contact_model: point, discrete_contact_approximation: lagged}
# Logs on the plant's steps: a log sample at t shows the plant's state as of its last step.
log_period_s: 0.004
perturbations:
  - window: [7.4, 7.6]
    direction: normal
    magnitude_N: 4.0
  - window: [9.4, 9.6]
    direction: normal
    magnitude_N: 4.0
robot: !KukaRobot
  letter_height_m: 0.10
  center_xy: [0.6, 0.0]
  gains: learned
  control_cost_R: 0.01
  tool_model: apparent_mass
  max_stiffness_N_per_m: 5000.0
  pen_force_N: 2.0
  controller_period: 0.002
  estimator: kalman
  estimator_bandwidth_hz: 25.0
  sensors:
    encoder_noise_rad: 2.0e-5
    encoder_step_rad: 5.99211245e-6
    ft_noise_N: 0.05
    ft_bias_N: 0.05
    ft_cutoff_hz: 100.0
