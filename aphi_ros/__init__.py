"""aphi_ros: what every aphi node shares on the ROS side.

The node base class (parameters, QoS, the Jazzy main), the message conversions and the
lockstep protocol.  Imports rclpy and the message packages; never the controllers or the
simulator.
"""
