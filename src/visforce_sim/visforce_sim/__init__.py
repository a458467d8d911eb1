"""MuJoCo simulation of the constrained-robot station: 2-DOF direct-drive arm, steel wall, JR3 wrench sensor, fixed camera, LuGre joint friction."""
