"""MuJoCo simulation of the constrained-robot station (arm, wall, JR3, camera, LuGre)."""
