# The control of allegro_real_monte_carlo (issue 20): the same 30 draws of the seed and the two
# in-band pushes (0.2-0.5 N, 0.1 s, in the paper's plane, one in a stiff and one in a compliant
# part of the letter), on allegro_write_e: the ideal sensing (exact encoders, a 0.1 mm camera with
# no latency) on the nominal hand (the controller's own model). What the real sensing and the
# hand's errors cost is the difference between the two sweeps.
#   cewrite sweep allegro_ideal_monte_carlo --out runs/allegro_ideal_mc --workers 1
job: simulate
paired_control: true     # each task also runs without its pushes, to the last one's recovery: the pushes' deviations from it
base: allegro_write_e
random:
  n: 30
  seed: 0
  keys:
    random_seed: {integers: [0, 1000000]}   # the encoding, decoding and the sensors' noise
    perturbations[0].window: {uniform: [1.85, 2.05], offset: [0.0, 0.1]}   # the letter's stiff part (K_n 1000-1600 N/m)
    perturbations[0].magnitude_N: {uniform: [0.2, 0.5]}
    perturbations[1].window: {uniform: [2.6, 3.15], offset: [0.0, 0.1]}    # its compliant part (K_n 200-330 N/m)
    perturbations[1].magnitude_N: {uniform: [0.2, 0.5]}
