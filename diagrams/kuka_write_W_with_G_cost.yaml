# Fig. 14: write "W" (LASA WShape's learned x_ref) 10 cm tall with the weights learned from "G":
# G's q_local (tangent, normal) applied along W's own reference frame, then the same LQR.
#   cewrite simulate kuka_write_W_with_G_cost --out runs/kuka_W/
letter:
  shape: WShape
  precision: local-diagonal  # the paper's model: this scenario reproduces its Figs. 13-14
timing: {settle_s: 0.5, writing_s: 10.0, hold_s: 0.5}
random_seed: 0
plant_config: {time_step: 0.001, contact_model: point, discrete_contact_approximation: lagged}
perturbations: []
robot: !KukaRobot
  weights_from:
    shape: GShape
    precision: local-diagonal  # the paper's model: this scenario reproduces its Figs. 13-14
  letter_height_m: 0.10
  center_xy: [0.6, 0.0]
  gains: learned
  control_cost_R: 0.01
  tool_model: apparent_mass
  pen_force_N: 2.0
  controller_period: 0.001
