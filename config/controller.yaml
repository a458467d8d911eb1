# visforce_control controller: adaptive visual position/force control (Dean-Leon et al.).
# Every gain is live-tunable: visforce param set /controller beta 2.0
# Table I of the paper gives K_d = diag(20, 1.65), gamma_s1,2 = 0.1, gamma_F1,2 = 0.01,
# alpha = 5, beta = 0.1, eta = 0.3, Gamma = 0.01, kappa = 20. Where this file differs it says
# why; `make compare` measures both (rows "Table I gains" and "tuned").
controller:
  ros__parameters:
    clock_mode: lockstep     # lockstep | realtime
    theorem: 2               # 1: eqs. (27)-(28); 2: + LuGre compensation, eqs. (32)-(33)
    vision_delay_s: 0.030    # lockstep: a frame is used 30 ms after capture (20 ms camera + tracking)
    sync_timeout_s: 2.0
    sched_priority: 25       # realtime clock: SCHED_FIFO priority of the controller's threads (0 = normal policy), below the sim's 30
    K_d: [20.0, 1.65]        # Table I (joint 2 at 4.0 rang at 10-20 Hz on the encoder counts and chattered the contact)
    alpha: 8.0               # Table I: 5.0; the estimated camera's 10-30 % velocity error leaves a lag ~ speed / alpha
    beta: 2.0                # Table I: 0.1; more normal damping on the stiff wall (4.0 is unstable at touchdown)
    eta: 0.3
    gamma_s1: 2.0            # Table I: 0.1; integral action against joint and contact friction
    gamma_s2: 2.0            # Table I: 0.1
    gamma_F1: 0.01
    gamma_F2: 0.01
    Gamma: 0.1               # Table I: 0.01; 0.5 let the tanh(xi_f S_q) columns of Y_f (Theta_f only grows) chatter joint 2 at 40 Hz late in the task
    kappa_s: 20.0
    kappa_F: 20.0
    v_s: 50.0                # tanh slopes of the continuous split (not given in the paper)
    v_f: 50.0
    xi_f: 50.0
    tau_limit: [7.16, 3.82]  # Yaskawa SGM-08A314 / SGM-04U3B4L peak torques [N m]
    dt: 0.001
    velocity_cutoff_hz: 12.0 # section X-A: 20 Hz; one 8192-count step is 0.77 rad/s for 1 ms, 20 Hz passes it into K_d (force ringing at 40-80 Hz); 10 Hz loses margin
    force_cutoff_hz: 0.0     # low-pass on lambda (0: off; its lag destabilises the force loop)
    init_time_s: 0.3         # JR3 bias zeroing under the high-gain PD hold
    hold_kp: [150.0, 15.0]
    hold_kd: [8.0, 0.8]
    contact_on_N: 1.0        # contact hysteresis
    contact_on_samples: 20   # 20 ms: a touchdown impact (20-160 N for a few ms) must not switch the force law on (its Delta F kicks the probe off)
    contact_off_N: 0.2
    contact_off_samples: 50
    min_contact_force_N: 0.5 # constrained phases track max(lambda_d, this + the next * |x_sd_dot|): at lambda_d ~ 0 N (where the ramps start) the probe floats off
    contact_force_per_px_s: 0.0   # sliding preload [N per px/s] (0: none needed on the sim's wall since its Coulomb friction is applied, see contact.coulomb)
    engage_tau_s: 0.05       # force law on: lambda_d blends from the measured force over this time constant (a step from the free law's push to lambda_d springs the probe off) [s]
    seek_px: 0.3             # a constrained phase before contact: free law, target 0.3 px into the surface (1 px hits it fast and bounces, 2 px diverges)
    force_limit_N: 40.0      # above this for force_limit_samples steps: latched safe stop
    force_limit_samples: 20  # 20 ms: a touchdown impact (20-40 N for a few ms, GUIDE.md) is no overload
    stop_damping: [4.0, 0.4]
    vision_timeout_s: 0.15   # vision older than this: HOLD on the encoders
    offset_rate_tau_s: 0.2   # camera-corrected image velocity: low-pass of the offset drift rate [s] (0: model velocity only)
    surface_normal: [1.0, 0.0]  # the wall's normal in the base frame, into free space
    estimate_error: 0.1      # 10 % error on l1, l2, alpha_s, h, theta, beta_s (section X)
    estimate_signs: [1.0, -1.0, 1.0, 1.0, -1.0, 1.0]
