# A parameter grid on the KUKA writing G with its two pushes (kuka_write_G): the LQR's control
# cost R times the point-mass tool model's mass in eq. (10). Both shape the Riccati gains
# (measured in reports/sweep_kuka_R_tool_grid.md). The tool model is fixed to point_mass: the
# shipped apparent_mass model ignores tool_mass_kg, and with it this grid's two masses gave the
# same runs to the last digit (its mass column was silently inert).
#   cewrite sweep kuka_R_tool_grid --out runs/kuka_R_tool --workers 2
#   python benchmarks/sweep_reports.py kuka_R_tool_grid runs/kuka_R_tool --out reports
job: simulate
base: kuka_write_G
grid:
  robot.tool_model: [point_mass]
  robot.control_cost_R: [0.003, 0.01, 0.03]
  robot.tool_mass_kg: [0.5, 3.0]
