# The Allegro with what a real Allegro senses and a hand that is not its model (issue 20): the
# shipped allegro_write_e_real over 30 seeds of the hand's randomisation (random_seed: pad
# friction and modulus, pen mass, radius and start, joint friction, motor gains, and the sensors'
# noise), each with two in-band pushes (0.2-0.5 N, 0.1 s, in the paper's plane) at random times
# in a stiff and a compliant part of the letter. Each task is one full simulation (~5.5 s simulated).
#   cewrite sweep allegro_real_monte_carlo --out runs/allegro_real_mc --workers 1
job: simulate
paired_control: true     # each task also runs without its pushes, to the last one's recovery: the pushes' deviations from it
base: allegro_write_e_real
random:
  n: 30
  seed: 0
  keys:
    random_seed: {integers: [0, 1000000]}   # the hand, its sensors and their noise
    perturbations[0].window: {uniform: [1.85, 2.05], offset: [0.0, 0.1]}   # the letter's stiff part (K_n 1000-1600 N/m)
    perturbations[0].magnitude_N: {uniform: [0.2, 0.5]}
    perturbations[1].window: {uniform: [2.6, 3.15], offset: [0.0, 0.1]}    # its compliant part (K_n 200-330 N/m)
    perturbations[1].magnitude_N: {uniform: [0.2, 0.5]}
