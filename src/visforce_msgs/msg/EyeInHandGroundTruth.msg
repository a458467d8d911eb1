# Simulator ground truth of the eye-in-hand station (Gans et al., SIPVS). For tests and
# reports ONLY: controllers must never subscribe to this.
#
# header.stamp    : sim time of the physics step this describes.
# header.frame_id : the goal camera frame ("camera_goal") that camera_in_goal refers to.

std_msgs/Header header

float64[] q                        # [rad] true joint positions
float64[] q_dot                    # [rad/s] true joint velocities
bool[] at_joint_limit              # per joint: on (within 1 mrad of) its range's end
geometry_msgs/Pose camera_in_goal  # pose of the current camera frame in the goal camera frame
                                   # (x, u*phi of eq. 11 are its translation and rotation)
float64 d_star                     # [m] distance of the target plane from the goal camera
uint32[] feature_ids               # the target's points, ids as the point tracker reports them
float64[] feature_u                # [px] true projection of each point in the current image
float64[] feature_v                # [px]
float64[] feature_depth            # [m] depth z_j of each point in the current camera frame
bool[] feature_in_view             # in the image and in front of the camera

uint8 WATCHDOG_OK=0
uint8 WATCHDOG_REJECTED=1
uint8 WATCHDOG_TIMEOUT=2
uint8 watchdog_state
uint32 rejected_commands
uint32 timeouts
