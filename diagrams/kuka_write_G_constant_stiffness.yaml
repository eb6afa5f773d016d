# Baseline of Fig. 13: the same letter and pushes as kuka_write_G with constant isotropic gains
# of the same mean stiffness (mean of trace(K_t) / 2 of the learned gains), damping from the LQR
# of a constant weight with the same R and tool model.
#   cewrite simulate kuka_write_G_constant_stiffness --out runs/kuka_G_constant/
letter:
  shape: GShape
  precision: local-diagonal  # the paper's model: this scenario reproduces its Figs. 13-14
timing: {settle_s: 0.5, writing_s: 10.0, hold_s: 0.5}
random_seed: 0
plant_config: {time_step: 0.001, contact_model: point, discrete_contact_approximation: lagged}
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
  gains: constant
  control_cost_R: 0.01
  tool_model: apparent_mass
  pen_force_N: 2.0
  controller_period: 0.001
