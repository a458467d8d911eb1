"""30 Hz image-feature tracking for the fixed camera."""

# Nodes the component container (``visforce_tools container``) can create: class -> (module,
# node name).
COMPONENTS = {"TrackerNode": ("visforce_vision.tracker_node", "tracker")}
