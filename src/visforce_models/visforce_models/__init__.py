"""Models the plant and the controller share, in one place.

Modules:
    camera   eq. (7) of Dean-Leon et al.: CameraParams, project, unproject
    planar   the 2R arm's kinematics, eqs. (5), (6), (9), (10), with estimated parameters
    filters  the 2nd-order Butterworth low-pass (section X)
    model    the arms' MJCF descriptions (installed in share/visforce_models/models/) and the
             Pinocchio model of the constrained arm

Nothing here imports rclpy, and nothing imports a simulator package.
"""
