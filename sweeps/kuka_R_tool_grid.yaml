# A parameter grid on the KUKA writing G with its two pushes (kuka_write_G): the LQR's control
# cost R times the tool model's mass in eq. (10). Both shape the Riccati gains (measured in
# reports/sweep_kuka_R_tool_grid.md: a smaller R is stiffer, a lighter tool model is softer;
# the 3 kg / R = 0.01 cell is kuka_write_G itself).
#   cewrite sweep kuka_R_tool_grid --out runs/kuka_R_tool --workers 2
#   python benchmarks/sweep_reports.py kuka_R_tool_grid runs/kuka_R_tool --out reports
job: simulate
base: kuka_write_G
grid:
  robot.control_cost_R: [0.003, 0.01, 0.03]
  robot.tool_mass_kg: [0.5, 3.0]
