"""MuJoCo simulation of the constrained-robot station (arm, wall, JR3, camera, LuGre)."""

# Nodes the component container (``visforce_tools container``) can create: class -> (module,
# node name).
COMPONENTS = {
    "SimNode": ("visforce_sim.sim_node", "sim"),
    "EchoController": ("visforce_sim.echo_controller", "echo_controller"),
}
