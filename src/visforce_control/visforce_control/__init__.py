"""Adaptive visual position/force control, trajectory designer, visual-servo library."""

# Nodes the component container (``visforce_runtime container``) can create: class -> (module,
# node name).
COMPONENTS = {
    "DesignerNode": ("visforce_control.designer_node", "designer"),
    "ControllerNode": ("visforce_control.controller_node", "controller"),
    "ServoNode": ("visforce_control.servo_node", "servo"),
    "ArmNode": ("visforce_control.arm_node", "arm"),
}
