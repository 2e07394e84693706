"""aphi_control: NMPC controllers, estimator and ROS 2 nodes for aerial physical interaction."""
