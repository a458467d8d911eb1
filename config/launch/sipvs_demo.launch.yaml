# The eye-in-hand graph of Gans et al. (SIPVS), in the namespace /eih: the TX90 station (sim),
# the point tracker, the servo (one of four laws), the arm (twist -> joint velocities) and a
# recorder.
#   visforce launch config/launch/sipvs_demo.launch.yaml method:=sipvs goal:=runs/x/goal.yaml
#   ros2 launch visforce_bringup sipvs_demo.launch.yaml ...     (on a full ROS 2 install)
# `make demo-sipvs` runs it for each law on both paper tasks and writes the figures and
# metrics.json from the bags. Camera images are not recorded (27 MB per second of sim time);
# the tracked features and the ground truth are.
launch:
- arg: {name: clock, default: lockstep, description: "lockstep or realtime"}
- arg: {name: sim_time, default: "true", description: "the recorder logs /clock time (true for lockstep)"}
- arg: {name: bag, default: "runs/manual-sipvs/bag", description: "rosbag2 directory to record"}
- arg: {name: record, default: "true", description: "run the recorder"}
- arg: {name: duration, default: "30.0", description: "sim time to run [s] (0: forever)"}
- arg: {name: method, default: sipvs, description: "ibvs, pbvs, vs25d or sipvs"}
- arg: {name: ibvs_depth, default: adaptive, description: "IBVS depths: true, desired or adaptive"}
- arg: {name: goal, default: "", description: "goal features file (empty: teach with /eih/servo/teach_goal)"}
- arg: {name: save_goal, default: "", description: "write the goal taught by servo/teach_goal here"}
- arg: {name: teach, default: "false", description: "teach the goal from the first tracked frame (start at the goal: start_from pose_error, pose_error [0,0,0,0,0,0])"}
- arg: {name: start_from, default: pose_error, description: "pose_error or q"}
- arg: {name: joint_limit_policy, default: stop, description: "the arm at a joint limit: stop (halt, as the TX90 faults) or freeze (hold that joint, servo on)"}
- arg: {name: pose_error, default: "[-0.25, -0.2, -0.1, 0.5749, 0.0859, 1.0954]", description: "start pose in the goal frame [x (m), u phi (rad)]"}
- arg: {name: config, default: "$(find-pkg-share visforce_bringup)/config", description: "parameter files"}
- arg: {name: intra, default: "true", description: "messages between the components skip DDS"}
# the sim's first step waits for every subscriber of the topics published from that step on
# (the recorder's above all); the recorder takes /clock on the lockstep clock
- let: {name: clock_wait, value: "/clock=1,", if: $(and $(var sim_time) $(var record))}
- let: {name: clock_wait, value: "", unless: $(and $(var sim_time) $(var record))}
- let: {name: rec_wait, value: "/eih/joint_states=2,/eih/sim/ground_truth=2,/eih/servo/state=1,/eih/features=2,/eih/twist_cmd=2,/eih/camera_twist=2,/eih/joint_velocity_cmd=2,/eih/camera/camera_info=4", if: $(var record)}
- let: {name: rec_wait, value: "/eih/sim/ground_truth=1,/eih/features=1,/eih/twist_cmd=1,/eih/camera_twist=1,/eih/camera/camera_info=3", unless: $(var record)}
- push_ros_namespace: {namespace: /eih}
# sim, arm, servo (and the recorder) in one process: every message between them is delivered
# inside it (docs/ARCHITECTURE.md, "Processes"); the tracker and the renderer have their own
- node:
    if: $(var record)
    pkg: visforce_runtime
    exec: container
    name: station
    output: screen
    param:
    - {from: $(var config)/eih_sim.yaml}
    - {from: $(var config)/arm.yaml}
    - {from: $(var config)/servo.yaml}
    - name: components
      value:
      - "visforce_cli::Recorder"
      - "visforce_control::ServoNode"
      - "visforce_control::ArmNode"
      - "visforce_sim::EyeInHandSimNode"
    - {name: use_intra_process_comms, value: $(var intra)}
    - {name: recorder.all, value: true}
    - {name: recorder.exclude_regex, value: "^/clock$|image_raw$|debug_image$"}
    - {name: recorder.output, value: $(var bag)}
    - {name: recorder.compression, value: lz4}
    - {name: recorder.use_sim_time, value: $(var sim_time)}
    - {name: servo.method, value: $(var method)}
    - {name: servo.ibvs_depth, value: "'$(var ibvs_depth)'"}  # quoted: 'true' is a string here
    - {name: servo.goal_file, value: "$(var goal)"}
    - {name: servo.save_goal_file, value: "$(var save_goal)"}
    - {name: servo.teach_first_frame, value: $(var teach)}
    - {name: arm.clock_mode, value: $(var clock)}
    - {name: arm.joint_limit_policy, value: $(var joint_limit_policy)}
    - {name: sim.clock_mode, value: $(var clock)}
    - {name: sim.max_duration_s, value: $(var duration)}
    - {name: sim.start_from, value: $(var start_from)}
    - {name: sim.initial_pose_error, value: $(var pose_error)}
    - {name: sim.lockstep.wait_for_subscribers, value: 1}
    - {name: sim.lockstep.wait_for_image_subscribers, value: 1}
    - {name: sim.lockstep.wait_for_topics, value: "$(var clock_wait)$(var rec_wait)"}
- node:
    unless: $(var record)
    pkg: visforce_runtime
    exec: container
    name: station
    output: screen
    param:
    - {from: $(var config)/eih_sim.yaml}
    - {from: $(var config)/arm.yaml}
    - {from: $(var config)/servo.yaml}
    - name: components
      value:
      - "visforce_control::ServoNode"
      - "visforce_control::ArmNode"
      - "visforce_sim::EyeInHandSimNode"
    - {name: use_intra_process_comms, value: $(var intra)}
    - {name: servo.method, value: $(var method)}
    - {name: servo.ibvs_depth, value: "'$(var ibvs_depth)'"}  # quoted: 'true' is a string here
    - {name: servo.goal_file, value: "$(var goal)"}
    - {name: servo.save_goal_file, value: "$(var save_goal)"}
    - {name: servo.teach_first_frame, value: $(var teach)}
    - {name: arm.clock_mode, value: $(var clock)}
    - {name: arm.joint_limit_policy, value: $(var joint_limit_policy)}
    - {name: sim.clock_mode, value: $(var clock)}
    - {name: sim.max_duration_s, value: $(var duration)}
    - {name: sim.start_from, value: $(var start_from)}
    - {name: sim.initial_pose_error, value: $(var pose_error)}
    - {name: sim.lockstep.wait_for_subscribers, value: 1}
    - {name: sim.lockstep.wait_for_image_subscribers, value: 1}
    - {name: sim.lockstep.wait_for_topics, value: "$(var clock_wait)$(var rec_wait)"}
- node:
    pkg: visforce_vision
    exec: point_tracker
    name: point_tracker
    output: screen
    param:
    - {from: $(var config)/point_tracker.yaml}
