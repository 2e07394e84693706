"""The pure core: model, controllers, estimator, parameters.  No rclpy, no message packages."""
