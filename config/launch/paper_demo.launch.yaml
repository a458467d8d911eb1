# The paper-1 graph (Dean-Leon et al.): sim, tracker, designer, controller and recorder.
#   visforce launch config/launch/paper_demo.launch.yaml bag:=runs/x/bag clock:=lockstep
#   ros2 launch visforce_bringup paper_demo.launch.yaml     (on a full ROS 2 install)
# `make demo` runs it and then writes the figures and metrics.json from the bag.
# Time: every message is stamped with sim time by the sim (or the designer, from /clock);
# no control node needs rclpy's sim-time clock. The recorder takes its log times from /clock
# on the lockstep clock (use_sim_time, as `ros2 bag record --use-sim-time` does), so a bag
# lasts the run's sim time and replays at the sim's pace; on the wall clock it logs wall time.
launch:
- arg: {name: clock, default: lockstep, description: "lockstep or realtime"}
- arg: {name: sim_time, default: "true", description: "use /clock (true for lockstep)"}
- arg: {name: bag, default: "runs/manual/bag", description: "rosbag2 directory to record"}
- arg: {name: duration, default: "12.5", description: "sim time to run [s]"}
- arg: {name: theorem, default: "2", description: "1 or 2 (with LuGre compensation)"}
- arg: {name: seed, default: "0", description: "sim noise seed"}
- arg: {name: task, default: "", description: "task file (empty: the paper's task)"}
- arg: {name: config, default: "$(find-pkg-share visforce_bringup)/config", description: "parameter files"}
- arg: {name: intra, default: "true", description: "with compose: messages between the components skip DDS (visforce_runtime.intra)"}
- arg: {name: compose, default: "true", description: "recorder, designer, controller and sim in one process (visforce_runtime container)"}
- arg: {name: record_in_sim, default: "false", description: "with compose:=false: the recorder shares the sim's process, so the sim's 1 kHz topics reach it without crossing processes (false: a process of its own)"}
# the sim's first step waits for every subscriber of the topics published from that step on
# (the recorder's above all); /clock only exists on the lockstep clock
- let: {name: clock_wait, value: "/clock=2,", if: $(var sim_time)}
- let: {name: clock_wait, value: "", unless: $(var sim_time)}
# compose:=true (what `make demo` runs, on both clocks): the four 1 kHz nodes are components of one
# process; every message between them is delivered inside it (docs/ARCHITECTURE.md,
# "Processes"). The tracker (and the sim's renderer) keep processes of their own.
- node:
    if: $(var compose)
    pkg: visforce_runtime
    exec: container
    name: station
    output: screen
    param:
    - {from: $(var config)/designer.yaml}
    - {from: $(var config)/controller.yaml}
    - {from: $(var config)/sim.yaml}
    - name: components
      value:
      - "visforce_cli::Recorder"
      - "visforce_control::DesignerNode"
      - "visforce_control::ControllerNode"
      - "visforce_sim::SimNode"
    - {name: use_intra_process_comms, value: $(var intra)}
    - {name: recorder.all, value: true}
    # /clock is not recorded: every message carries its step's stamp, and a replay makes
    # /clock from the bag time (visforce bag play ... -p clock_hz:=1000.0)
    - {name: recorder.exclude_regex, value: "^/clock$"}
    - {name: recorder.output, value: $(var bag)}
    - {name: recorder.compression, value: lz4}
    - {name: recorder.use_sim_time, value: $(var sim_time)}
    - {name: designer.sim_clock, value: $(var sim_time)}
    - {name: designer.task_file, value: "$(var task)"}
    - {name: controller.clock_mode, value: $(var clock)}
    - {name: controller.theorem, value: $(var theorem)}
    - {name: sim.clock_mode, value: $(var clock)}
    - {name: sim.max_duration_s, value: $(var duration)}
    - {name: sim.seed, value: $(var seed)}
    - {name: sim.lockstep.wait_for_subscribers, value: 2}
    - {name: sim.lockstep.wait_for_image_subscribers, value: 2}
    - {name: sim.lockstep.wait_for_topics, value: "$(var clock_wait)/sim/ground_truth=1,/jr3/wrench=2,/camera/camera_info=3,/tracker/features=3,/trajectory/desired=2,/controller/state=1,/joint_effort_cmd=2"}
- node:
    pkg: visforce_vision
    exec: tracker
    name: tracker
    output: screen
    param:
    - {from: $(var config)/tracker.yaml}
# compose:=false (`python -m visforce_bringup.demo --clock realtime --compose false`): one
# process per node, each with its own SCHED_FIFO priority (sched_priority in config/); with
# record_in_sim:=true the recorder is a component of the sim's process.
- node:
    if: $(and $(not $(var compose)) $(var record_in_sim))
    pkg: visforce_runtime
    exec: container
    name: sim_station
    output: screen
    param:
    - {from: $(var config)/sim.yaml}
    - name: components
      value:
      - "visforce_cli::Recorder"
      - "visforce_sim::SimNode"
    - {name: use_intra_process_comms, value: $(var intra)}
    - {name: recorder.all, value: true}
    - {name: recorder.exclude_regex, value: "^/clock$"}
    - {name: recorder.output, value: $(var bag)}
    - {name: recorder.compression, value: lz4}
    - {name: recorder.use_sim_time, value: $(var sim_time)}
    - {name: sim.clock_mode, value: $(var clock)}
    - {name: sim.max_duration_s, value: $(var duration)}
    - {name: sim.seed, value: $(var seed)}
    - {name: sim.lockstep.wait_for_subscribers, value: 2}
    - {name: sim.lockstep.wait_for_image_subscribers, value: 2}
    - {name: sim.lockstep.wait_for_topics, value: "$(var clock_wait)/sim/ground_truth=1,/jr3/wrench=2,/camera/camera_info=3,/tracker/features=3,/trajectory/desired=2,/controller/state=1,/joint_effort_cmd=2"}
- node:
    if: $(and $(not $(var compose)) $(not $(var record_in_sim)))
    pkg: visforce_cli
    exec: recorder
    name: recorder
    output: screen
    param:
    - {name: all, value: true}
    - {name: exclude_regex, value: "^/clock$"}
    - {name: output, value: $(var bag)}
    - {name: compression, value: lz4}
    - {name: use_sim_time, value: $(var sim_time)}
- node:
    unless: $(var compose)
    pkg: visforce_control
    exec: designer
    name: designer
    output: screen
    param:
    - {from: $(var config)/designer.yaml}
    - {name: sim_clock, value: $(var sim_time)}
    - {name: task_file, value: "$(var task)"}
- node:
    unless: $(var compose)
    pkg: visforce_control
    exec: controller
    name: controller
    output: screen
    param:
    - {from: $(var config)/controller.yaml}
    - {name: clock_mode, value: $(var clock)}
    - {name: theorem, value: $(var theorem)}
- node:
    if: $(and $(not $(var compose)) $(not $(var record_in_sim)))
    pkg: visforce_sim
    exec: sim
    name: sim
    output: screen
    param:
    - {from: $(var config)/sim.yaml}
    - {name: clock_mode, value: $(var clock)}
    - {name: max_duration_s, value: $(var duration)}
    - {name: seed, value: $(var seed)}
    - {name: lockstep.wait_for_subscribers, value: 2}
    - {name: lockstep.wait_for_image_subscribers, value: 2}
    - {name: lockstep.wait_for_topics, value: "$(var clock_wait)/sim/ground_truth=1,/jr3/wrench=2,/camera/camera_info=3,/tracker/features=3,/trajectory/desired=2,/controller/state=1,/joint_effort_cmd=2"}
