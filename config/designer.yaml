# visforce_control designer: the trajectory designer (Dean-Leon et al., section X-B).
# Run: designer --ros-args --params-file config/designer.yaml [-p use_sim_time:=true]
# With use_sim_time it publishes one /trajectory/desired sample per /clock message;
# otherwise rate_hz on the wall clock. Task format: config/tasks/paper_constrained.yaml.
designer:
  ros__parameters:
    # task_file: /path/to/task.yaml   # default (empty): the installed
    #                                 # share/visforce_bringup/config/tasks/paper_constrained.yaml
    task_file: ""          # read-only after start; a bad file is logged, the node stays IDLE
    autostart: true        # start the task as soon as its start point is known
    rate_hz: 250.0         # [Hz] wall-clock sample rate (not used with use_sim_time) [1, 10000];
                           # the realtime controller carries the latest sample to each 1 kHz
                           # state (second-order hold): 250 Hz leaves 2 cores CPU for the loop
    frame_id: camera_optical  # header.frame_id of the samples
    start_delay_s: 0.031   # [s] sim time: a task waiting for its first tracked position starts
                           # at that frame's capture + this (the controller's vision_delay_s +
                           # one step: the frame has surely arrived), so a lockstep run starts
                           # on the same step every time [0, 1]
    # Limits every task is validated against (tunable live; apply to the next load):
    limits.l1: 0.4              # [m] nominal link 1 length [0.01, 10]
    limits.l2: 0.3              # [m] nominal link 2 length [0.01, 10]
    limits.reach_margin_m: 0.005  # [m] radius within [|l1-l2| + m, l1+l2 - m] [0, 1]
    limits.min_abs_sin_q2: 0.05   # elbow singularity margin along every path [0, 0.99]
    limits.force_max_N: 15.0      # [N] largest desired force [0, 1000]
    limits.max_duration_s: 3600.0 # [s] longest segment [0, 1e6]
    limits.path_step_px: 0.5      # [px] spacing of the points each path is checked at [0, 100]
