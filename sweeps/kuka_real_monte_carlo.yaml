# Domain-randomised Monte Carlo of the KUKA on an arm that is not its model (issue 19, item 5):
# kuka_write_G_real with, per task, a new robot (robot.plant.seed: the link and pen inertias, the
# joint friction, drawn per purpose from it), the delays, the friction
# levels and the sensor noise drawn around the shipped values, and the two 4 N pushes at random
# times within 0.1 s of the compliant (7.4 s) and the stiff (9.4 s) sections, each along the local
# normal or tangent: every task has its compliant/stiff push pair (deviation ratio per task).
# Success: the letter written (no divergence), mean pen force 2 +- 0.2 N, contour RMSE <= 1 mm.
# random_seed stays the base's 0: it also seeds the on-the-fly encoding, so every task writes the
# same G (but encodes it again, ~2.6 s per task: the sweep engine has no shared letter yet), and
# the sensor noise and jitter realisations repeat across tasks (their levels are drawn). Once the
# scenario's seed is split per purpose, draw the simulation seed here as well.
#   cewrite sweep kuka_real_monte_carlo --out runs/kuka_real_mc --workers 1
job: simulate
base: kuka_write_G_real
random:
  n: 200
  seed: 19
  keys:
    robot.plant.seed: {integers: [0, 1000000]}
    robot.actuation_delay_s: {uniform: [0.001, 0.003]}
    robot.plant.sensing_delay_s: {uniform: [0.0005, 0.002]}
    robot.plant.friction_error: {uniform: [0.1, 0.5]}
    robot.sensors.encoder_noise_rad: {uniform: [1.0e-5, 4.0e-5]}
    robot.sensors.ft_noise_N: {uniform: [0.02, 0.1]}
    perturbations[0].window: {uniform: [7.3, 7.5], offset: [0.0, 0.2]}
    perturbations[1].window: {uniform: [9.3, 9.5], offset: [0.0, 0.2]}
    perturbations[0].direction: {choice: [normal, tangent]}
    perturbations[1].direction: {choice: [normal, tangent]}
