"""ROS 2-style command line for this workspace (run, launch, topic, param, bag), rosbag2 MCAP recorder and player, reports, and the test harness."""
