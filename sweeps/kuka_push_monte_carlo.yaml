# Monte Carlo pushes on the KUKA writing G (the LQG issue's push study): the shipped kuka_write_G
# (learned LQR impedance) with its first push drawn at random - a start time uniform over the
# writing time, 0.2 s long, along the local normal or tangent, a magnitude N(4, 1) N - and its
# second push moved out of the way (a 1 ms push of 0 N at the end). Each task is one full
# simulation (~11 s simulated); the per-push metrics come from metrics.json (deviation along the
# push, local stiffness). The draws are seeded: the same spec gives the same pushes.
#   cewrite sweep kuka_push_monte_carlo --out runs/kuka_push_mc --workers 2
#   python benchmarks/sweep_reports.py kuka_push_monte_carlo runs/kuka_push_mc --out reports
job: simulate
base: kuka_write_G
grid:
  perturbations[1].magnitude_N: [0.0]
  perturbations[1].window: [[10.9, 10.901]]
random:
  n: 200
  seed: 0
  keys:
    perturbations[0].window: {uniform: [1.0, 10.2], offset: [0.0, 0.2]}
    perturbations[0].direction: {choice: [normal, tangent]}
    perturbations[0].magnitude_N: {normal: [4.0, 1.0]}
