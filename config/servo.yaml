# visforce_control servo: the four laws of Gans et al. (SIPVS) on the tracked points. Node
# `servo` in the namespace /eih. Switch the law live: visforce param set /eih/servo method pbvs
/eih/servo:
  ros__parameters:
    method: sipvs                 # ibvs | pbvs | vs25d | sipvs
    ibvs_depth: adaptive          # IBVS depths: true | desired (z*) | adaptive (section 6)
    goal_file: ""                 # taught goal (ids, u, v); empty: call servo/teach_goal
    d_star: 0.6                   # [m] the known goal depth of the perfect-depth baselines
    # IBVS and SIPVS use the target's 4 outer corners (the paper's 4-point target): their
    # image term sums over the points, so 16 points would quadruple it against the pose term
    # (and leave a 30 Hz loop with 50-70 ms of delay no stable gain that converges in ~10 s).
    # The homography of PBVS, 2.5D VS and SIPVS is fitted to every tracked point.
    use_ids: [0, 5, 11, 14]
    homography_all_points: true
    # Gains, one set per law (a switch of `method` takes that law's): all converge the
    # section-5 and -6 tasks in 10-12 s where they converge (the paper: ~9.5 s). k_v = 0
    # satisfies eq. (33), k_v < 1/k.
    ibvs:  {k: 0.5, k_xi: 5.0, k_v: 0.0, gamma_theta: 1.0}
    pbvs:  {k: 0.5, k_xi: 5.0, k_v: 0.0}
    vs25d: {k: 0.5, k_xi: 5.0, k_v: 0.0}
    sipvs: {k: 0.5, k_xi: 5.0, k_v: 0.0, gamma_theta: 1.0, gamma_d: 1.0}
    theta0: 2.0                   # [1/m] initial 1/z_j* (true: ~1.6)
    d_star0: 0.3                  # [m] initial d* estimate (true: 0.6)
