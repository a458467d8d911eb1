# Simulator ground truth for the constrained-robot station. For tests and reports ONLY:
# controllers must never subscribe to this.
#
# header.stamp    : sim time of the physics step this describes.
# header.frame_id : world frame (robot base), x/y span the horizontal motion plane.

std_msgs/Header header

float64[2] q               # [rad] true joint positions (before encoder quantisation)
float64[2] q_dot           # [rad/s] true joint velocities
geometry_msgs/Point tip    # [m] probe tip position in the world frame
float64[2] marker_pixel    # [px] true (u, v) of the tip marker by projection, eq. (7)
bool in_contact            # probe tip touches the wall
float64 normal_force       # [N] normal contact force the wall exerts on the tip (>= 0)
float64 tangential_force   # [N] tangential contact force magnitude (Coulomb + viscous)
float64 penetration        # [m] tip penetration into the wall (>= 0)
float64[2] lugre_z         # [rad] LuGre bristle states z (eq. 29), per joint
float64[2] lugre_friction  # [N*m] LuGre joint friction torques F (eq. 29), per joint
float64[2] tau_applied     # [N*m] torque actually applied (after watchdog and saturation)

uint8 WATCHDOG_OK=0        # a valid, fresh command is applied
uint8 WATCHDOG_REJECTED=1  # last command rejected (NaN/Inf, wrong length or names): safe torque
uint8 WATCHDOG_TIMEOUT=2   # no command in time: safe torque (zero plus damping)
uint8 watchdog_state
uint32 rejected_commands   # total commands rejected since start/reset
uint32 timeouts            # total command timeouts since start/reset
