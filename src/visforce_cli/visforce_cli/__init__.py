"""ROS 2 command-line stand-ins for any graph: run, launch, topic, param, bag, report.

Generic ROS tooling: nothing here imports the papers' packages. Reports are found through the
``visforce.reports`` entry point group (:mod:`visforce_cli.report`).
"""

# Nodes the component container (``visforce_runtime container``) can create: class -> (module,
# node name). ``components: ['visforce_cli::Recorder']``.
COMPONENTS = {
    "Recorder": ("visforce_cli.recorder_node", "recorder"),
    "Player": ("visforce_cli.player_node", "player"),
    "Talker": ("visforce_cli.demo_nodes", "talker"),
    "Listener": ("visforce_cli.demo_nodes", "listener"),
}
