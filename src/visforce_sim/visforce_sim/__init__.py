"""MuJoCo stations: the constrained robot (arm, wall, JR3, camera, LuGre) and the eye-in-hand
TX90 (wrist camera over a planar ArUco target)."""

# Nodes the component container (``visforce_runtime container``) can create: class -> (module,
# node name).
COMPONENTS = {
    "SimNode": ("visforce_sim.sim_node", "sim"),
    "EyeInHandSimNode": ("visforce_sim.eih_sim_node", "sim"),
    "EchoController": ("visforce_sim.echo_controller", "echo_controller"),
}
