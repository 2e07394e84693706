# Schema of the maneuver node (values: config/nodes.yaml; a scenario sets them).
# Every maneuver parameter may change while the node runs: the trajectory is rebuilt.
maneuver:
  times:
    type: double_array
    unit: s
    description: Waypoint times.
    validation: {min_length: 1, increasing: true, custom: [maneuver_lengths]}
    read_only: false
  positions:
    type: double_array
    unit: m
    description: End-effector waypoints in F_W, 3 per waypoint.
    validation: {custom: [maneuver_lengths]}
    read_only: false
  yaws:
    type: double_array
    unit: rad
    description: Yaw reference per waypoint.
    validation: {custom: [maneuver_lengths]}
    read_only: false
  force_times:
    type: double_array
    unit: s
    description: Times of the force reference steps.
    validation: {min_length: 1, custom: [maneuver_lengths]}
    read_only: false
  forces:
    type: double_array
    unit: N
    description: Force reference f_r in F_S from each force_times entry on, 3 per step (force on the robot, a push < 0).
    validation: {custom: [maneuver_lengths]}
    read_only: false
  phase_times:
    type: double_array
    unit: s
    description: Start times of the task phases.
    validation: {min_length: 1, custom: [maneuver_lengths]}
    read_only: false
  phase_names:
    type: string_array
    unit: "-"
    description: Task phase names, one per phase_times entry (reported on /diagnostics).
    validation: {not_empty: true, custom: [maneuver_lengths]}
    read_only: false
  diagnostics_every:
    type: integer
    unit: "1"
    description: Phase diagnostics every this many periods (and at once on a phase change).
    validation: {ge: 1}
    read_only: false
  goal_speed:
    type: double
    unit: m/s
    description: Mean speed of the path to a live goal pose (topic aphi/maneuver/goal_pose); the path takes max(distance / goal_speed, goal_min_duration).
    validation: {gt: 0.0, le: 2.0}
    read_only: false
  goal_min_duration:
    type: double
    unit: s
    description: Shortest duration of the path to a live goal pose.
    validation: {gt: 0.0, le: 60.0}
    read_only: false
