# Image-plane point features extracted from one camera frame.
#
# header.stamp    : capture time of the image the features come from (NOT the time the
#                   tracker finished). Consumers compute latency as now - header.stamp.
# header.frame_id : optical frame of the camera that took the image.

std_msgs/Header header

uint8 TRACKING=0   # every listed feature was found in this frame (point trackers: at least
                   # one point is tracked; see point_status)
uint8 LOST=1       # the marker was not found (occluded, out of view); u/v are empty (point
                   # trackers: no point is tracked)
uint8 ERROR=2      # the frame could not be processed (bad encoding, size, step...); see reason
uint8 status

string reason               # human-readable cause when status != TRACKING, else ""

uint32[] ids                # feature (marker/point) identifiers, one per feature
float64[] u                 # [px] column coordinate, +right; pixel centres at integers, (0,0) = centre of top-left pixel
float64[] v                 # [px] row coordinate, +down; same convention as u (OpenCV)
uint8[] point_status        # per feature, TRACKING or LOST (empty: all as status); a LOST
                            # point keeps its id and has u = v = NaN
float64 quality             # [0..1] detection confidence (1 = full, unoccluded marker)
float64 processing_time_s   # [s] wall time spent on this frame inside the tracker
