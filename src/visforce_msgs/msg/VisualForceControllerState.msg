# Every internal signal of the adaptive visual position/force controller
# (Dean-Leon et al., eqs. (10)-(33)), published at the control rate for tuning.
#
# header.stamp : stamp of the joint state this control step answered.
# Image quantities are in px (image u right, v down), force quantities in N, joint
# quantities in rad, rad/s and N*m.

std_msgs/Header header

uint8 PHASE_INIT=0         # zeroing the wrench bias, high-gain PD hold
uint8 PHASE_FREE=1         # free motion, Q = I, J_phi = 0
uint8 PHASE_CONTACT=2      # contact detected (hysteresis), force terms ramping on
uint8 PHASE_CONSTRAINED=3  # constrained motion with force terms on
uint8 PHASE_HOLD=4         # vision stale or lost: trajectory stopped, holding on encoders
uint8 PHASE_STOP=5         # force limit exceeded: robot stopped safely
uint8 phase

uint8 theorem              # 1 = Theorem 1 (eqs. 27-28), 2 = Theorem 2 with LuGre (32-33)

float64[2] x_s             # [px] image position used by the law (camera fused with encoders)
float64[2] x_s_dot         # [px/s] image velocity used by the law
float64[2] delta_x_s       # [px] Delta x_s = x_s - x_sd (eq. 13)
float64[2] delta_x_s_dot   # [px/s] Delta x_s_dot (eq. 13)
float64[2] s_s_delta       # [px/s] S_s_delta (eq. 13)
float64[2] s_vs            # [px/s] visual manifold S_vs (eq. 15)
float64 lambda_meas        # [N] measured normal contact force (bias removed)
float64 delta_lambda       # [N] Delta lambda = lambda - lambda_d (eq. 14)
float64 delta_f            # [N*s] Delta F = integral of Delta lambda (eq. 14)
float64 s_f_delta          # [N*s] S_F_delta (eq. 14)
float64 s_vf               # [N*s] force manifold S_vF (eq. 15)
float64[2] s_q_hat         # [rad/s] uncalibrated joint error surface S_q_hat (eq. 17)
float64[2] q_dot_r         # [rad/s] nominal joint velocity reference (eq. 16)
float64[] theta_hat        # parameter estimate Theta_hat (eqs. 28 / 33), regressor order
float64[2] tau             # [N*m] commanded torque after saturation
bool[2] tau_saturated      # true where the torque limit clipped the command
bool vision_stale          # true when the last valid image is older than the stale limit
float64 vision_age_s       # [s] age of the last valid image feature at this step
float64 compute_time_s     # [s] wall time of this control step
string hold_reason         # why the desired sample is not followed (refused: outside the
                           # image, the workspace or the speed envelope, malformed) or why the
                           # controller stopped (force supervision); "" while following
uint32 rejected_inputs     # inputs refused since start or reset (every topic, and desired
                           # samples outside the envelope)
