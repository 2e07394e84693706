"""aphi_base: what the simulator and the controllers share, and nothing of either.

Pure Python (no rclpy, no message packages): errors, the config reader, the parameter
dataclasses of the robot, its sensors and its world, rotations, the wrench map, the rotor
limits and the task reference (waypoint trajectory, reference horizon).
"""
