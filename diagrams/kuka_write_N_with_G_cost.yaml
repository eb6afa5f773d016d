# Fig. 14: write "N" (LASA NShape's learned x_ref) 10 cm tall with the weights learned from "G":
# G's q_local (tangent, normal) applied along N's own reference frame, then the same LQR.
robot: kuka
letter:
  shape: NShape
weights_from:
  shape: GShape
letter_height_m: 0.10
center_xy: [0.6, 0.0]
writing_duration_s: 10.0
settle_s: 0.5
hold_s: 0.5
gains: learned
control_cost_R: 0.01
tool_mass_kg: 3.0
pen_force_N: 2.0
perturbations: []
time_step: 0.001
controller_period: 0.001
seed: 0
