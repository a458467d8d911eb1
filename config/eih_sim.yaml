# visforce_sim eih_sim: the eye-in-hand station of Gans et al. (SIPVS), a Staubli TX90 with a
# wrist camera over a planar ArUco target, simulated in MuJoCo. Every value is a ROS parameter
# of the node `sim` in the namespace /eih (run it with `-r __ns:=/eih`); ranges are enforced
# by the node. The station's parameters are EyeInHandConfig's table (visforce_sim.eyeinhand):
# those not set here (velocity_limits, goal_position, target.*, ...) keep its defaults, listed
# with their ranges and units in docs/PARAMETERS.md.
/eih/sim:
  ros__parameters:
    clock_mode: lockstep          # lockstep | realtime
    max_duration_s: 0.0           # stop stepping after this sim time (0 = run forever)
    publish_ground_truth: true    # sim/ground_truth, for tests and reports only
    start_from: pose_error        # pose_error (initial_pose_error) | q (initial_q)
    # [x (m), u phi (rad)]: the camera's start pose in the goal frame (eq. 11's e_p). The
    # paper's section-6 experiment; section 5 is [0.12, -0.27, -0.16, 1.16, -0.54, -2.44]
    initial_pose_error: [-0.25, -0.2, -0.1, 0.5749, 0.0859, 1.0954]
    acceleration_limits: [10.0, 10.0, 10.0, 10.0, 10.0, 10.0]  # [rad/s^2] per joint
    camera:
      rate_hz: 30.0               # [Hz] the paper's camera
      latency_s: 0.02             # [s] capture to publication
      focal_px: 400.0             # [px] 640 x 480, 77 x 62 deg field of view
    lockstep:
      command_timeout_s: 2.0      # [s wall] wait for the arm's answer; then zero velocity
      start_timeout_s: 30.0       # [s wall] wait this long for the graph before stepping alone
    realtime:
      command_timeout_s: 0.005    # [s] no fresh command for this long -> zero velocity
