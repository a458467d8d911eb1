# The 12 s task of Dean-Leon et al., section X-B, for the trajectory designer
# (visforce_control designer, core visforce_control.trajectory).
#
#   0 - 3.5 s free motion from wherever the tool tip is onto the surface v = 136 px: fast to
#             1.4 px short of it (2.5 s), then slowly to 0.1 px short (1 s)
#   3.5 - 5 s onto the surface line and still there (contact is made in this span or just
#             before it; the controller switches its force law on at contact)
#   5 - 8 s   constrained: 0 -> 5 N normal force while u goes 230 -> 299 px
#   8 - 12 s  constrained: 5 -> 7.5 N while u goes back 299 -> 230 px
#   > 12 s    the end (230, 136) px and 7.5 N are held
#
# The paper's free motion ends on the surface at 3 s. Ending there at speed throws the tip
# onto the steel wall (the estimated camera and arm leave the tip up to 0.3 px ahead of the
# desired one at the end of a fast approach, and an impact costs about 4 N per mm/s): here the
# approach slows down before the wall and reaches its line at rest.
#
# Task YAML format (every key; anything else is rejected, naming the key):
#
# task:                      (required) the only top-level key
#   name: STRING             (required) published as task_name in every sample
#   surface:                 (optional; required by approach/constrained segments)
#     v_px: NUMBER           [px] the surface is the image line v = v_px; free space is
#                            v < v_px (the paper's y = 136 px; x_b = 0.014754 m in the base)
#     tolerance_px: NUMBER   [px] (default 0.5) how far off the line a constrained segment's
#                            `to` (and its start, after another constrained segment) may be
#     overshoot_max_px: NUMBER [px] (default 3.0) how far beyond the line (v > v_px) any point
#                            may be asked for: a free/approach segment may end that far inside
#                            so that the tip is surely in contact before the force phases,
#                            and a constrained segment may start from there
#   start: current | [u, v]  (default current) where the first segment starts: `current` =
#                            the first TRACKING /tracker/features position (the task clock
#                            starts then); [u, v] = a fixed point in px
#   segments:                (required, non-empty list, at most 1000) run in order; each moves
#                            the desired position in a straight image line from the previous
#                            segment's end (or the start) to `to`, with the quintic blend
#                            s = 10 tau^3 - 15 tau^4 + 6 tau^5 (zero velocity and acceleration
#                            at both ends: C^2 at every junction)
#     - name: STRING         (optional, default segmentN) for logs
#       type: free | approach | constrained
#                            (required) the published phase: free = PHASE_FREE (Q = I,
#                            J_phi = 0), approach = PHASE_APPROACH (free motion expected to end
#                            in contact), constrained = PHASE_CONSTRAINED (force terms on)
#       duration_s: NUMBER   [s] (required) > 0 and <= 3600
#       to: [u, v]           [px] (required) the segment's end point; inside the image (pixel
#                            centres, u in [0, width-1], v in [0, height-1]), not deeper than
#                            overshoot_max_px into the surface, reachable (base-frame radius in
#                            [|l1-l2| + margin, l1+l2 - margin]) and away from the elbow
#                            singularity (|sin q2| > limits.min_abs_sin_q2) along the whole
#                            path; constrained: on the surface line within tolerance_px
#       force_N: [from, to]  [N] (constrained segments only, required there) the desired
#                            normal force ramps from `from` to `to` with the same blend;
#                            0 <= force <= limits.force_max_N; `from` must equal the force at
#                            the end of the previous segment (0 after free/approach segments
#                            and at the start), and a free/approach segment may only follow a
#                            constrained one that ends at 0 N (no force jumps)
#
# Robot/camera limits (l1, l2, margins, force_max_N) are parameters of the designer node
# (config/designer.yaml), not part of the task. A task is loaded at start from the
# `task_file` parameter or at run time with the /designer/load_task service (LoadTask).
task:
  name: paper_constrained
  surface: {v_px: 136.0, tolerance_px: 0.5, overshoot_max_px: 3.0}
  start: current            # in the sim the tool tip starts near (230, 100) px
  segments:
    - {name: approach, type: free, duration_s: 2.5, to: [230.0, 134.6]}
    - {name: near, type: approach, duration_s: 1.0, to: [230.0, 135.9]}
    - {name: settle, type: approach, duration_s: 1.5, to: [230.0, 136.0]}
    - {name: push_out, type: constrained, duration_s: 3.0, to: [299.0, 136.0], force_N: [0.0, 5.0]}
    - {name: push_back, type: constrained, duration_s: 4.0, to: [230.0, 136.0], force_N: [5.0, 7.5]}
