"""30 Hz image-feature tracking: the fixed camera's tool-tip marker and the eye-in-hand
camera's target points."""

# Nodes the component container (``visforce_runtime container``) can create: class -> (module,
# node name).
COMPONENTS = {
    "TrackerNode": ("visforce_vision.tracker_node", "tracker"),
    "PointTrackerNode": ("visforce_vision.point_tracker_node", "point_tracker"),
}
