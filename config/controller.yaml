# visforce_control controller: adaptive visual position/force control (Dean-Leon et al.).
# Every gain is live-tunable: visforce param set /controller beta 2.0
# Table I of the paper gives K_d = diag(20, 1.65), gamma_s1,2 = 0.1, gamma_F1,2 = 0.01,
# alpha = 5, beta = 0.1, eta = 0.3, Gamma = 0.01, kappa = 20. Where this file differs it says
# why; `make compare` measures both (rows "Theorem 2, Table I gains" and "Theorem 2 (config)"); the
# gains below came from a search over the paper task (README, "How the gains were chosen").
controller:
  ros__parameters:
    clock_mode: lockstep     # lockstep | realtime
    theorem: 2               # 1: eqs. (27)-(28); 2: + LuGre compensation, eqs. (32)-(33)
    vision_delay_s: 0.030    # lockstep: a frame is used 30 ms after capture (20 ms camera + tracking)
    sync_timeout_s: 2.0
    first_sample_timeout_s: 0.2  # an input not received since (re)start: its first sample may
                                 # have gone out before the subscription matched
    sched_priority: 25       # realtime clock: SCHED_FIFO priority of the controller's threads (0 = normal policy), below the sim's 30
    K_d: [5.3, 0.77]         # Table I: diag(20, 1.65); a count of the 8192-count encoders kicks the joint by K_d/H x 0.77 mrad per step, so 20 made the tip jitter +-4 mm/s at rest and hit the wall at that speed
    alpha: 4.5               # Table I: 5.0
    beta: 1.1                # Table I: 0.1; normal damping on the stiff wall (the true inertia's H q_ddot_r feeds the force error back with gain ~ beta H / |J_phi|: beta >= 0.6 destabilises the contact when theta_hat nears the plant's)
    eta: 2.6                 # Table I: 0.3
    gamma_s1: 10.0           # Table I: 0.1; integral action against joint and contact friction
    gamma_s2: 0.4            # Table I: 0.1
    gamma_F1: 0.01
    gamma_F2: 0.01
    Gamma: 0.17              # Table I: 0.01; Gamma = diag(Gamma x Gamma_scale of each column's group)
    Gamma_scale: [0.9, 0.9, 0.1, 0.3]  # per regressor group: inertial base parameters, B_t, sigma_12, Y_f (chosen with Gamma by a search, see README)
    kappa_s: 20.0
    kappa_F: 20.0
    v_s: 50.0                # tanh slopes of the continuous split (not given in the paper)
    v_f: 50.0
    xi_f: 50.0
    tau_limit: [7.16, 3.82]  # Yaskawa SGM-08A314 / SGM-04U3B4L peak torques [N m]
    dt: 0.001
    velocity_cutoff_hz: 6.7  # section X-A: 20 Hz; with K_d 5.3 the filter's lag is affordable and each encoder count passes less into the law
    force_cutoff_hz: 0.0     # low-pass on lambda (0: off; its lag destabilises the force loop)
    init_time_s: 0.3         # JR3 bias zeroing under the high-gain PD hold
    hold_kp: [150.0, 15.0]
    hold_kd: [8.0, 0.8]
    contact_on_N: 0.45       # contact detected above this for contact_on_samples steps: at a touchdown (a few N for a few ms) the force law takes over within 3 ms, before the tip rebounds
    contact_on_samples: 3
    contact_off_N: 0.2
    contact_off_samples: 50
    min_contact_force_N: 0.47  # contact floor: force-controlled phases track max(lambda_d, this + the next * |x_sd_dot|) (at lambda_d ~ 0 the probe floats off)
    contact_force_per_px_s: 0.0   # sliding preload [N per px/s] (0: none needed on the sim's wall since its Coulomb friction is applied, see contact.coulomb)
    engage_tau_s: 0.015      # force law on: lambda_d blends from the measured force over this time constant [s] (0: a step)
    seek_speed_px_s: 0.13    # a constrained phase that finds the tip short of the wall seeks it at this speed [px/s] (impact ~ 4 N per mm/s; 0.13 px/s = 0.27 mm/s)
    force_from_approach: true  # force terms on at contact in approach phases too (tracking the contact floor)
    force_limit_N: 40.0      # above this for force_limit_samples steps: latched safe stop
    force_limit_samples: 20  # 20 ms: a touchdown impact (tens of N for a few ms) is no overload
    reverse_force_limit_N: 5.0  # a wall that pulls (the tip on its far side): the same stop
    wrench_range_N: 200.0    # the JR3's rated range: a reading beyond it is a fault, refused
    # the desired-trajectory envelope: a sample outside it is refused and the last one inside
    # held at rest (hold_reason in /controller/state); the paper task stays far inside
    image_size: [640.0, 480.0]                   # [px]
    workspace_px: [0.0, 0.0, 639.0, 479.0]       # [px] u_min, v_min, u_max, v_max
    desired_speed_max_px_s: 300.0                # the paper task: < 100 px/s
    desired_accel_max_px_s2: 5000.0              # the paper task: < 200 px/s^2
    desired_jump_px: 5.0     # beyond speed_max dt between samples; a task starts at the tip
    desired_force_rate_max_N_s: 200.0
    stop_damping: [4.0, 0.4]
    vision_timeout_s: 0.15   # vision older than this: HOLD on the encoders
    offset_rate_tau_s: 0.2   # camera-corrected image velocity: low-pass of the offset drift rate [s] (0: model velocity only)
    surface_normal: [1.0, 0.0]  # the wall's normal in the base frame, into free space
    estimate_error: 0.1      # 10 % error on l1, l2, alpha_s, h, theta, beta_s (section X)
    estimate_signs: [1.0, -1.0, 1.0, 1.0, -1.0, 1.0]
