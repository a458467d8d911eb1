"""The node runtime every visforce node stands on (think ``rclcpp_components`` plus
``realtime_tools``).

Modules:
    node_main   executor choice, ``main`` with a clean stop on SIGINT/SIGTERM
    spec        one declarative parameter table per core config (no rclpy)
    params      that table declared on a node: descriptors, ranges, live validation
    intra       intra-process delivery between the nodes of one process
    container   the component container (``visforce_runtime container``)
    msgutil     message types by name, field paths, YAML/dict conversion
    fastmsg     generated per-type message builders for the 1 kHz path
    cdr         a generated per-type CDR encoder
    rt          SCHED_FIFO with SCHED_RESET_ON_FORK
    lockstep    the frame gate of lockstep graphs
    rejects     counting and throttled logging of refused input
    testing     isolated ROS domains and in-process / subprocess nodes for tests
"""
