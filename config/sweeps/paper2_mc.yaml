# A Monte Carlo of paper 2 (Gans et al., SIPVS) on the experiment's task (section 6: the
# TX90's start pose), in-process episodes (visforce_bringup.sipvs_episode: every frame rendered
# and tracked with Lucas-Kanade, as the graph does), the four laws side by side (the grid).
# Format: visforce_bringup/sweep_spec.py. Run: visforce sweep THIS_FILE [--draws N]
# One 20 s episode renders and tracks 600 frames: 4 runs took 22 s on 2 workers here, so 10
# draws x 4 laws take about 4 min.
#
# What is uncertain, each drawn anew for every draw:
# - the depths: the plate's height off by +-5 cm (the goal depth d* = 0.6 m moves with it;
#   PBVS, 2.5D VS and IBVS "desired" keep their nominal d* = 0.6 m), and SIPVS's initial
#   depth estimate d_hat*(0) 0.2-1.0 m;
# - the calibration: the servo's focal lengths off by +-5 % (the camera's are not);
# - the tracker: Gaussian pixel noise of 0-0.5 px on every tracked point.
sweep:
  name: paper2_mc
  task: servo
  draws: 10
  seed: 0
  noise_seed_start: 1
  fixed:
    episode.task: experiment
    episode.duration_s: 20.0
  parameters:
    station.target.position[2]: {uniform: [-0.045, 0.055]}
    servo.d_star0: {uniform: [0.2, 1.0]}
    episode.focal_error: {uniform: [-0.05, 0.05]}
    episode.pixel_noise_px: {uniform: [0.0, 0.5]}
  grid:
    servo.method: [sipvs, ibvs, pbvs, vs25d]
