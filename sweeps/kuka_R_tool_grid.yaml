# A parameter grid on the KUKA writing G with its two pushes (kuka_write_G): the LQR's control
# cost R times the tool model's mass in eq. (10). Both shape the Riccati gains: a small R or a
# light tool model gives stiffer gains (smaller push deviations, larger commanded forces).
#   cewrite sweep kuka_R_tool_grid --out runs/kuka_R_tool --workers 2
#   python benchmarks/sweep_reports.py kuka_R_tool_grid runs/kuka_R_tool --out reports
job: simulate
base: kuka_write_G
grid:
  robot.control_cost_R: [0.003, 0.01, 0.03]
  robot.tool_mass_kg: [0.5, 3.0]
