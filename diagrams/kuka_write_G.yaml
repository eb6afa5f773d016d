# Fig. 13: write "G" (LASA GShape, encoded on the fly with seed 0) 10 cm tall on the table with
# the LQR impedance of its learned Q_t; the same 4 N push along the local normal, 0.2 s long,
# once in a compliant section (t = 7.4 s, normal stiffness ~ 890 N/m) and once in a stiff
# section (t = 9.4 s, ~ 2900 N/m). Friction pen/paper 0.3 (models/kuka), pen force 2 N. The LQR is
# designed on the arm's apparent mass at the pen tip; the controller acts on the exact state.
#   cewrite simulate kuka_write_G --out runs/kuka_G/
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
  gains: learned
  control_cost_R: 0.01
  tool_model: apparent_mass
  pen_force_N: 2.0
  controller_period: 0.001
