# A 4.6 s version of the paper's task, for the integration test and quick checks: free motion
# to 2 px short of the surface, slowly to 0.1 px short, onto its line (the tip touches there,
# or the controller's seek makes the touchdown at the start of the constrained phase), then
# slide 15 px while the force ramps to 3 N.
task:
  name: short_constrained
  surface: {v_px: 136.0, tolerance_px: 0.5, overshoot_max_px: 3.0}
  start: current
  segments:
    - {name: approach, type: free, duration_s: 1.5, to: [230.0, 134.0]}
    - {name: near, type: approach, duration_s: 0.7, to: [230.0, 135.9]}
    - {name: settle, type: approach, duration_s: 1.0, to: [230.0, 136.0]}
    - {name: press, type: constrained, duration_s: 0.4, to: [232.0, 136.0], force_N: [0.0, 2.0]}
    - {name: slide, type: constrained, duration_s: 1.0, to: [245.0, 136.0], force_N: [2.0, 3.0]}
