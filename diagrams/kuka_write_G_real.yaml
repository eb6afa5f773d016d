# The LQR impedance with a Kalman state observer of kuka_write_G_lqg on an arm that is not its model: every link's mass and
# inertia off by up to +-10 % (each its own draw), the pen and its mount +-30 %, Coulomb and
# viscous joint friction at iiwa-class levels (+-30 % per joint), a 2 +- 1 ms actuation delay and
# a 1 +- 0.5 ms sensing delay, encoder noise and joint torque sensor noise. The errors are drawn
# from random_seed and reported in metrics.json ("plant"); the controller, its LQR design and its
# Kalman filter keep the nominal model and are told none of them (docs/method.md, "A plant that
# is not the model"). The control: --set robot.estimator=perfect robot.predictor_delay_s=0
# robot.disturbance_compensation=0 (the exact state, same plant; the state predictor and the
# disturbance observer act on the filter's estimate).
#   cewrite simulate kuka_write_G_real --out runs/kuka_G_real/
letter:
  shape: GShape
  precision: local-diagonal
timing: {settle_s: 0.5, writing_s: 10.0, hold_s: 0.5}
random_seed: 0
plant_config: {time_step: 0.001, contact_model: point, discrete_contact_approximation: lagged}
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
  pen_force_kp: 2.0      # 1: an 8 Hz normal-force limit cycle after a push in 5 of 20 seeds (reports/kuka_real.md)
  pen_force_i_max_N: 5.0  # 1 N leaves the integral clamped by the gravity the model misses (reports/kuka_real.md)
  # The normal damping through the arm's apparent mass along z (6-8 kg at the tip): the pen
  # bouncing on the paper's contact stiffness (6-10 Hz) is damped by the state, not by the force
  # reading the loop's delay makes late (reports/kuka_real_delays.md: without it the pen lifts
  # from 4 ms of actuation delay on).
  pen_down_damping_per_s: 40.0
  controller_period: 0.002
  estimator: kalman
  estimator_bandwidth_hz: 25.0
  # The pen force from the iiwa's own joint torque sensors, tared in the air before the pen
  # touches down (the gravity the driver's model misses as link mass errors; reports/kuka_real.md,
  # 2026-12-22). The add-on wrist sensor: --set robot.force_sensor=wrist (and robot.tare_s=0 to
  # start on the paper, as before).
  force_sensor: joint_torque
  tare_s: 0.15
  pen_up: {descent_speed_m_per_s: 0.01}   # the approach: 1 mm above the paper, down in 0.1 s
  actuation_delay_s: 0.002
  # The controller's own nominal joint friction (docs/method.md, "The controller on the real
  # plant"): the Coulomb levels fed forward, tanh(v / 0.02 rad/s) at the estimated velocity; the
  # viscous damping cancelled only to 0.7 x nominal (the friction's +-30 % lower bound: never a
  # negative net damping). Before: the model files' 0.5 N m s/rad cancelled on every joint, which
  # the wrist joints (0.2-0.3 true) do not have.
  friction_model:
    coulomb_N_m: [0.8, 0.8, 0.5, 0.5, 0.3, 0.2, 0.2]
    viscous_N_m_s_per_rad: [0.7, 0.7, 0.42, 0.42, 0.21, 0.14, 0.14]
    coulomb_velocity_rad_per_s: 0.02
  # The impedance acts on the filter's estimate propagated over the nominal 3 ms loop delay (2 ms
  # actuation + 1 ms sensing; the plant's draw is never told): the delay otherwise costs the
  # impedance ~k tau of its damping (reports/kuka_push_identification.md).
  predictor_delay_s: 0.003
  # Half the Kalman filter's disturbance estimate cancelled (a disturbance observer: what the
  # friction model leaves of each robot's own friction, the inertia errors): the identified damping
  # ratio's median error 0.15 at 2 ms (0.24 without; reports/kuka_push_study_real_2ms.md).
  disturbance_compensation: 0.5
  sensors:
    encoder_noise_rad: 2.0e-5
    encoder_step_rad: 5.99211245e-6
    ft_noise_N: 0.05
    ft_bias_N: 0.05
    ft_cutoff_hz: 100.0
    torque_noise_N_m: 0.1
  plant:
    link_mass_error: 0.10
    link_inertia_error: 0.10
    pen_mass_error: 0.30
    coulomb_N_m: [0.8, 0.8, 0.5, 0.5, 0.3, 0.2, 0.2]
    viscous_N_m_s_per_rad: [1.0, 1.0, 0.6, 0.6, 0.3, 0.2, 0.2]
    friction_error: 0.30
    actuation_jitter_s: 0.001
    sensing_delay_s: 0.001
    sensing_jitter_s: 0.0005
