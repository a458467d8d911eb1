# visforce_control arm: camera twist -> joint velocities of the TX90 through the Pinocchio
# camera Jacobian (Gans et al., eq. 3). Node `arm` in the namespace /eih.
/eih/arm:
  ros__parameters:
    clock_mode: lockstep          # lockstep | realtime
    camera_frame: camera_optical  # the optical frame in the robot description
    servo_delay_s: 0.035          # lockstep: a frame's twist acts 35 ms after its capture
                                  # (20 ms camera latency + tracking + the law)
    sync_timeout_s: 5.0           # lockstep: wall wait for a missing twist
    twist_timeout_s: 0.2          # realtime: an older twist commands zero
    manipulability_threshold: 0.02  # damped least squares below this sqrt(det J J^T)
    max_damping: 0.05             # DLS lambda at a singularity
    limit_margin_rad: 0.02        # a joint this close to a range end is not driven further
    joint_limit_policy: stop      # stop: halt at a joint's range end (the TX90 faults there,
                                  # as in the paper's IBVS experiment); freeze: servo on
