# A gain grid of paper 1: Theorem 2's image gain alpha and force gain beta, each point over the
# same 10 draws of paper1_mc.yaml's uncertainty (the grid runs every draw at every point).
# Format: visforce_bringup/sweep_spec.py. Run: visforce sweep THIS_FILE (about 1 min here)
sweep:
  name: paper1_gain_grid
  task: constrained
  draws: 10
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
  grid:
    controller.alpha: [3.0, 4.5, 7.0]    # config 4.5
    controller.beta: [0.8, 1.1]          # config 1.1
