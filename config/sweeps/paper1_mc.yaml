# `make sweep`: a 100-draw Monte Carlo of paper 1 (Dean-Leon et al., "Image-based adaptive
# position/force control of a constrained robot", section X's task), in-process episodes
# (visforce_bringup.episode: the projected marker with pixel noise, no rendering) on a local
# Dask cluster. Format: visforce_bringup/sweep_spec.py. Run: visforce sweep THIS_FILE
#
# What is uncertain, each drawn anew for every draw:
# - the controller's estimate of the robot and camera: l1, l2, alpha_s, h, theta, beta_s each
#   off by up to +-10 % (section X: 10 %), independently (make compare only flips signs);
# - the plant's LuGre joint friction: Coulomb and static levels each 0.85-1.15 x nominal (the
#   Theorem 2 compensator keeps its nominal estimate);
# - the JR3: its bias bound 0-2 N (the bias itself is drawn from the noise seed at the start,
#   and the controller zeroes it in INIT) and its force noise 0.02-0.1 N;
# - an unmodelled payload at the tip, 0-0.2 kg;
# - the wall's position: its image line 135.7-136.3 px, against the task's 136 px;
# - the tracker's pixel noise, 0.05-0.2 px.
sweep:
  name: paper1_mc
  task: constrained
  draws: 100
  seed: 0
  noise_seed_start: 1
  fixed:
    episode.duration_s: 12.5
  parameters:
    estimate.l1: {uniform: [-0.1, 0.1]}
    estimate.l2: {uniform: [-0.1, 0.1]}
    estimate.alpha_s: {uniform: [-0.1, 0.1]}
    estimate.h: {uniform: [-0.1, 0.1]}
    estimate.theta: {uniform: [-0.1, 0.1]}
    estimate.beta_s: {uniform: [-0.1, 0.1]}
    sim.lugre.Fc: {uniform: [0.85, 1.15], relative: true}
    sim.lugre.Fs: {uniform: [0.85, 1.15], relative: true}
    sim.jr3.force_bias_max: {uniform: [0.0, 2.0]}
    sim.jr3.force_noise_std: {uniform: [0.02, 0.1]}
    sim.payload_kg: {uniform: [0.0, 0.2]}
    sim.wall_v_px: {uniform: [135.7, 136.3]}
    episode.pixel_noise_px: {uniform: [0.05, 0.2]}
  # `visforce sweep config/sweeps/paper1_mc.yaml --study`: a TPE search over the force and
  # image gains, each trial on the same first 4 draws, mean force and image RMS minimised
  study:
    trials: 16
    draws_per_trial: 4
    aggregate: mean
    objectives: [force_rms_error_N, image_rms_error_px]
    sampler_seed: 0
    space:
      controller.alpha: {float: [2.0, 10.0], log: true}   # config 4.5 (Table I: 5)
      controller.beta: {float: [0.5, 1.5]}                # config 1.1
      controller.Gamma: {float: [0.0, 0.5]}               # config 0.17
