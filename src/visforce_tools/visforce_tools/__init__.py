"""ROS 2-style CLI (run, launch, topic, param, bag), recorder, reports, test harness."""

# Nodes the component container (``visforce_tools container``) can create: class -> (module,
# node name). ``components: ['visforce_tools::Recorder']``.
COMPONENTS = {
    "Recorder": ("visforce_tools.recorder_node", "recorder"),
    "Player": ("visforce_tools.player_node", "player"),
    "Talker": ("visforce_tools.demo_nodes", "talker"),
    "Listener": ("visforce_tools.demo_nodes", "listener"),
}
