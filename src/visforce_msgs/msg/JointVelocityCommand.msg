# Joint velocity command from a controller to a velocity-controlled robot (or simulator).
#
# header.stamp : the stamp of the sensor_msgs/JointState this command answers. In lockstep
#                mode the simulator advances one physics step only when the command whose
#                stamp equals its current state stamp arrives.
# header.frame_id : unused ("").

std_msgs/Header header

string[] name      # joint names, in the same order as velocity; must match the robot's joints
float64[] velocity # [rad/s] joint velocities, one per name; finite values only
