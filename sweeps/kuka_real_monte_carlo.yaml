# Domain-randomised Monte Carlo of the KUKA on an arm that is not its model (issue 19, item 5):
# kuka_write_G_real with, per task, a new draw of every plant error (random_seed: the link and pen
# inertias, the joint friction, the delays' jitter, the sensor noise), the delays, the friction
# levels and the sensor noise drawn around the shipped values, and the first push at a random
# time, direction and magnitude (the second push stays in the stiff section at 9.4 s, so every
# task has the compliant/stiff pair only when its first push lands in a compliant part; the
# ratio is read from the per-push stiffness). Success: the letter written (no divergence), mean
# pen force 2 +- 0.2 N, contour RMSE <= 1 mm.
# Until the scenario's seed is split per purpose (encoding vs simulation), random_seed also
# seeds the on-the-fly encoding: pin the letter with --set base letter.artifact (the study
# benchmarks/bench_kuka_real.py does) so that every task writes the same G.
#   cewrite sweep kuka_real_monte_carlo --out runs/kuka_real_mc --workers 1
job: simulate
base: kuka_write_G_real
random:
  n: 200
  seed: 19
  keys:
    random_seed: {integers: [0, 1000000]}
    robot.actuation_delay_s: {uniform: [0.001, 0.003]}
    robot.plant.sensing_delay_s: {uniform: [0.0005, 0.002]}
    robot.plant.friction_error: {uniform: [0.1, 0.5]}
    robot.sensors.encoder_noise_rad: {uniform: [1.0e-5, 4.0e-5]}
    robot.sensors.ft_noise_N: {uniform: [0.02, 0.1]}
    perturbations[0].window: {uniform: [1.0, 8.8], offset: [0.0, 0.2]}
    perturbations[0].direction: {choice: [normal, tangent]}
    perturbations[0].magnitude_N: {uniform: [3.0, 5.0]}
