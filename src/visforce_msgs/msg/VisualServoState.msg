# State of an eye-in-hand visual-servo law (Gans et al., SIPVS, and the IBVS, PBVS and
# 2.5D VS baselines), published at the control rate.
#
# header.stamp    : stamp of the image features the step used.
# header.frame_id : camera frame in which the twist is expressed.

std_msgs/Header header

string method                 # "ibvs", "pbvs", "vs25d" or "sipvs"
bool active                   # false: the arm is held (too few points, no goal, ...): see reason
string reason                 # why the law is not active, else ""
uint32[] point_ids            # the tracked points the step used (the goal's ids)
float64[] e_i                 # image error, 2k entries (x1, y1, x2, y2, ...), normalised units
float64[6] e_p                # pose error [x/d*; u*phi] (eq. 11): x in units of d*, u*phi in rad
float64 d_star_hat            # [m] estimate of the depth d* of the target plane (eq. 31)
float64[] theta_hat           # [1/m] estimates theta_j = 1/z_j* per point (eq. 30)
float64[6] twist              # commanded camera twist (v [m/s], omega [rad/s]) in the camera frame
float64[6] twist_dot          # commanded camera acceleration (eq. 28) [m/s^2, rad/s^2]
float64 lyapunov              # V of eq. (34); NaN from a controller (V needs the true theta_j
                              # and d*, which only the ground truth has)
