# One sample of the desired image-space position / contact-force trajectory
# (Dean-Leon et al., sections VI and X-B). Produced by the trajectory designer.
#
# header.stamp    : the time this sample is for (sim time in lockstep).
# header.frame_id : the image frame the pixel coordinates refer to.

std_msgs/Header header

uint8 PHASE_IDLE=0         # no task loaded / task finished, hold position
uint8 PHASE_FREE=1         # free motion: Q = I, J_phi = 0, force terms off
uint8 PHASE_APPROACH=2     # free motion expected to end in contact with the surface
uint8 PHASE_CONSTRAINED=3  # constrained motion: force terms on, lambda_d tracked
uint8 phase

string task_name
float64 t_task             # [s] time since the task started

float64[2] x_sd            # [px] desired image position (u, v) of the tool-tip marker
float64[2] x_sd_dot        # [px/s] desired image velocity
float64[2] x_sd_ddot       # [px/s^2] desired image acceleration
float64 lambda_d           # [N] desired normal contact force (>= 0 pushes into the surface)
float64 lambda_d_dot       # [N/s] its time derivative
