"""ROS 2-style CLI (run, launch, topic, param, bag), recorder, reports, test harness."""
