# visforce_vision tracker: red emissive tool-tip marker on the fixed camera's frames.
tracker:
  ros__parameters:
    h_lo: 170            # hue band [0..179], wraps through 0 for red
    h_hi: 10
    s_min: 120           # minimum saturation
    v_min: 120           # minimum value
    mono_min: 200        # mono8 frames: intensity threshold
    weight_floor: 20     # sub-pixel weights: chroma below this counts for nothing
    sched_priority: 0    # SCHED_FIFO priority (0 = normal policy); 20 on 2 cores starves the renderer and the recorder
    min_area: 6          # [px] smaller blobs are noise / an occluded marker -> LOST
    roi_size: 64         # [px] search window around the last position
    expected_area_px: 0.0  # quality reference area (0 = learn from the frames)
    marker_id: 0
    debug_image: false   # publish /tracker/debug_image
