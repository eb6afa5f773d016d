# Leave-one-out over all of LASA: 30 shapes x 7 held-out demos = 210 encodings with the paper's
# local-diagonal precision model (otherwise default settings, seed 0; add local-full to the
# precision list, or run benchmarks/bench_loo.py, for the encoder's default model), each trained
# on the other six demos and scored on the held-out one beside the peers fitted on the same six:
# the plain per-time mean and covariance, the closed-form estimator of our model family
# (per-time mean, variances diagonal in its tangent/normal frame),
# GMR (10 components, conditioned on the phase) and ProMP (30 weights per coordinate).
# Metrics per task: <model>.loglik_per_step (nats), <model>.rmse (mm), rmse_ratio (x_ref over
# the mean), heldout_nll_per_step. Needs the bench extra (gmr, movement_primitives).
#   cewrite sweep lasa_loo --out runs/lasa_loo --workers 2
#   python benchmarks/sweep_reports.py lasa_loo runs/lasa_loo --out reports
job: encode
base: default
peers: [mean, tangent_normal, gmr, promp]
grid:
  shape: all
  heldout: [0, 1, 2, 3, 4, 5, 6]
  seed: [0]
  precision: [local-diagonal]
