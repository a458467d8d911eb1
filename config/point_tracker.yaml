# visforce_vision point_tracker: the eye-in-hand target's 16 ArUco corner points, detected by
# ArUco and tracked by pyramidal Lucas-Kanade (Gans et al., section 6). Node `point_tracker`
# in the namespace /eih.
/eih/point_tracker:
  ros__parameters:
    marker_ids: [0, 1, 2, 3]      # the target's markers; point ids are 4 * marker + corner
    dictionary: DICT_4X4_50
    win_size: 15                  # [px] LK window (odd)
    pyr_levels: 3                 # LK pyramid levels above full resolution
    fb_max_px: 0.5                # [px] forward-backward check: farther -> LOST
    motion_max_px: 1.0            # [px] planar-motion check: off the plate's homography -> LOST
    border_px: 3                  # [px] a point nearer the image edge is LOST
    redetect_period: 5            # [frames] ArUco drift correction while all are tracked
    lost_redetect_period: 1       # [frames] ArUco re-acquisition while a point is LOST
    refine_edges: true            # corners from the markers' straight edges (sub-0.05 px)
    debug_image: false            # publish ~/debug_image
