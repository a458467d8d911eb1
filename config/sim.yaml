# visforce_sim: the constrained-robot station (Dean-Leon et al. section X), simulated in MuJoCo.
# Every value is a ROS parameter of the `sim` node; ranges are enforced by the node. The
# station's parameters are StationConfig's table (visforce_sim.station): those not set here
# (tau_limit, payload_kg, lugre.sigma0, jr3.force_limit, camera.alpha_s, ...) keep its defaults,
# listed with their ranges and units in docs/PARAMETERS.md.
sim:
  ros__parameters:
    clock_mode: lockstep          # lockstep | realtime
    seed: 0                       # noise, JR3 bias; same seed + same commands = same run
    max_duration_s: 0.0           # stop stepping after this sim time (0 = run forever)
    initial_q: [-2.0866, 2.3787]  # [rad] tip in free space at (u, v) = (230, 100) px
    publish_ground_truth: true    # /sim/ground_truth, for tests and reports only
    sched_priority: 30            # realtime clock: SCHED_FIFO priority of the sim's threads [0 = normal, 98]:
                                  # on 2 cores the realtime graph otherwise misses most 1 ms deadlines

    lockstep:
      command_timeout_s: 2.0      # [s wall] wait for the command answering a state; then safe torque
                                  # (generous: a loaded machine must not change a lockstep run)
      start_timeout_s: 10.0       # [s wall] wait this long for a controller before stepping alone
      wait_for_topics: ""         # and these subscriber counts before step 0: "/topic=N,/topic=N"
                                  # (paper_demo.launch.yaml lists the recorder's topics)
    realtime:
      command_timeout_s: 0.005    # [s] no fresh command for this long -> safe torque (5 ms)
      cpu: 1                      # the loop's and the executor's threads on CPU 1 only (-1: any)

    camera:
      enabled: true
      rate_hz: 30.0               # [Hz] capture rate (one frame every 33 or 34 steps)
      render_priority: 0          # SCHED_FIFO priority of the renderer process (0 = normal policy)
      latency_s: 0.02             # [s] capture-to-publication delay (header.stamp = capture);
                                  # the frame renders meanwhile, so physics never waits for it
      max_in_flight: 1            # realtime: a capture while this many frames still render is
                                  # skipped ("frame dropped"): a render queue only adds latency
                                  # (4 deep: 120-140 ms, and the controller holds); lockstep waits

    jr3:
      noise_enabled: true
      force_noise_std: 0.05       # [N] per force axis
      torque_noise_std: 0.0025    # [N*m] per torque axis
      bias_enabled: true
      force_bias_max: 1.0         # [N] uniform random bias per axis at reset
      torque_bias_max: 0.05       # [N*m]
      filter_cutoff_hz: 0.0       # [Hz] optional 2nd-order low-pass on the JR3 output (0 = off)

    lugre:
      enabled: true

    contact:
      b_t: 2.0                    # [N*s/m] viscous tangential contact friction J^T B_t J q_dot
      mu: 0.15                    # Coulomb friction coefficient
      coulomb: applied            # applied: -mu lambda_n tanh(v_t / v_slip) on a frictionless
                                  # MuJoCo contact; mujoco: MuJoCo's elliptic cone, which lifts
                                  # a tip sliding under ~1 N off the wall every 4-8 ms
                                  # (python -m visforce_sim.contact_check prints both)
      v_slip: 0.002               # [m/s] applied Coulomb: 76 % of mu lambda_n at v_slip

    safe:
      damping: [2.0, 0.5]         # [N*m*s/rad] safe torque = -damping * q_dot
