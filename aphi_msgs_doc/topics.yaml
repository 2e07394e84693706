# The topic contract of the aphi node graph (machine-readable; test/test_graph_nodes.py compares
# it with the running graph through the rclpy graph API, and the simulator's start gate waits
# for the endpoints of every `lockstep: true` topic).
#
# Fields per topic:
#   type         ROS interface type (pkg/msg/Name)
#   frame        header.frame_id (child frame after a '->' for Odometry); '' if none
#   rate         nominal rate in simulated time (Hz, T_s = 4 ms -> 250 Hz; 'event' = on change)
#   id           the name the code uses for the topic (aphi_msgs_doc.contract.TOPICS.<id>)
#   qos          publisher QoS: reliability (reliable | best_effort), history keep_last depth,
#                durability (volatile unless transient_local is given: the last message is
#                kept for late joiners).  A reliable publisher also serves best-effort
#                subscribers (observers, recorders).  The 250 Hz topics keep 100 samples
#                (0.4 s): a reliable writer drops what a slow reader (the recorder) has not
#                acknowledged once its history is full.  The latched state topics (rate:
#                event) are transient_local on both sides: a late reader gets the newest value.
#                The rotor command's writer is transient_local too (its readers in the nodes stay
#                volatile): the recorder's reader can match after the first periods (seen: periods
#                0-5 missing from a recording on a loaded machine), and then still gets them.
#   publisher    publishing node(s)
#   subscribers  subscribing node(s); an entry {node: X, when: {param: [values]}} only exists
#                when parameter `param` of the graph has one of the values
#   lockstep     on the deterministic lockstep path (the simulator waits for these endpoints)
#   units        field units
# Names are relative to the graph's namespace (`aphi launch --namespace NS`, the launch file's
# `namespace` argument): topic `aphi/sim/imu` is /aphi/sim/imu without a namespace and
# /robot1/aphi/sim/imu under robot1; `clock` too (the nodes' sim time is remapped to it).  The
# code holds the names in the root namespace (TOPICS.imu == "/aphi/sim/imu") and qualifies them
# with aphi_msgs_doc.contract.in_namespace.
# Services (not topics, not in get_topic_names_and_types), private to their node: ~/start and
# ~/stop of rotorcraft (std_srvs/Trigger; /NS/rotorcraft/start), ~/tare of ft_bridge,
# ~/approach, ~/push, ~/slide, ~/retract of maneuver (start that phase of the loaded scenario).
# Live goals (no node of the graph publishes them; a user, Foxglove's publish panel or a script
# does): aphi/maneuver/goal_pose and aphi/maneuver/force_reference.
ignored: [/rosout, /parameter_events]
# The nodes of the graph and the module of each one's main() (setup.py's console scripts, the
# launcher, the simulator's start gate and the tests take this list; no other list exists).
nodes:
  simulator: aphi_sim.nodes.simulator_node
  rotorcraft: aphi_control.nodes.rotorcraft_node
  pom: aphi_control.nodes.pom_node
  ft_bridge: aphi_control.nodes.ft_bridge_node
  maneuver: aphi_control.nodes.maneuver_node
  admittance: aphi_control.nodes.admittance_node
  nmpc: aphi_control.nodes.nmpc_node
topics:
  clock:
    id: clock
    type: rosgraph_msgs/msg/Clock
    frame: ''
    rate: 250
    qos: {reliability: reliable, depth: 100}
    publisher: [simulator]
    subscribers: [rotorcraft, pom, ft_bridge, maneuver, admittance, nmpc]
    lockstep: true
    units: {clock: "simulated time; one message per control period T_s"}
  aphi/sim/imu:
    id: imu
    type: sensor_msgs/msg/Imu
    frame: body
    rate: 1000
    qos: {reliability: reliable, depth: 100}
    publisher: [simulator]
    subscribers: [pom, rotorcraft]
    lockstep: true
    units: {linear_acceleration: "m/s^2, specific force in F_B (+g on z in level hover)", angular_velocity: "rad/s in F_B", orientation: "unused (orientation_covariance[0] = -1)"}
  aphi/sim/mocap/pose:
    id: mocap
    type: geometry_msgs/msg/PoseStamped
    frame: world
    rate: 100
    qos: {reliability: reliable, depth: 20}
    publisher: [simulator]
    subscribers: [pom]
    lockstep: true
    units: {position: "m, body CoM in F_W", orientation: "R_world_body", stamp: "capture time (delivered sensors.mocap.latency later)"}
  aphi/sim/ft/wrench:
    id: ft_raw
    type: geometry_msgs/msg/WrenchStamped
    frame: ee
    rate: 1000
    qos: {reliability: reliable, depth: 100}
    publisher: [simulator]
    subscribers: [ft_bridge]
    lockstep: true
    units: {force: "N acting on the tip in F_E (tared, noisy)", torque: "N m about the tip in F_E"}
  aphi/sim/truth/odometry:
    id: truth_odometry
    type: nav_msgs/msg/Odometry
    frame: world -> body
    rate: 250
    qos: {reliability: best_effort, depth: 10}
    publisher: [simulator]
    subscribers: []
    lockstep: false
    units: {pose: "m and R_world_body of the CoM", twist.linear: "m/s in F_B", twist.angular: "rad/s in F_B"}
  aphi/sim/truth/contact_wrench:
    id: truth_contact_wrench
    type: geometry_msgs/msg/WrenchStamped
    frame: surface
    rate: 250
    qos: {reliability: best_effort, depth: 10}
    publisher: [simulator]
    subscribers: []
    lockstep: false
    units: {force: "N on the robot from the wall in F_S (y < 0 when pushing)", torque: "zero"}
  aphi/sim/truth/disturbance:
    id: truth_disturbance
    type: geometry_msgs/msg/WrenchStamped
    frame: world
    rate: 250
    qos: {reliability: best_effort, depth: 10}
    publisher: [simulator]
    subscribers: []
    lockstep: false
    units: {force: "N, the scenario's external force on the body at its CoM in F_W (ground truth: no controller sees it; published only when the scenario has disturbances)", torque: "zero"}
  aphi/rotorcraft/command:
    id: rotor_command
    type: sensor_msgs/msg/JointState
    frame: body
    rate: 250
    qos: {reliability: reliable, depth: 100, durability: transient_local}  # a late recorder still gets t = 0
    publisher: [nmpc]
    # the simulator's reader: the real-time warm-up waits for the command of each period (aphi_ros/rt_start.py)
    subscribers: [rotorcraft, {node: simulator, when: {sim.mode: [realtime]}}]
    lockstep: true
    units: {name: "rotor1..rotor6", velocity: "Hz (rev/s), rotor speed command", stamp: "the control period t_k it applies from"}
  aphi/rotorcraft/measured:
    id: rotor_measured
    type: sensor_msgs/msg/JointState
    frame: body
    rate: 1000
    qos: {reliability: reliable, depth: 100}
    publisher: [rotorcraft]
    subscribers: [simulator]
    lockstep: true
    units: {name: "rotor1..rotor6", velocity: "Hz (rev/s), actual speed over the physics step ending at the stamp"}
  aphi/pom/odometry:
    id: pom_odometry
    type: nav_msgs/msg/Odometry
    frame: world -> body
    rate: 250
    qos: {reliability: reliable, depth: 100}
    publisher: [pom]
    subscribers: [ft_bridge, nmpc]
    lockstep: true
    units: {pose: "m and R_world_body of the CoM", twist.linear: "m/s in F_B", twist.angular: "rad/s in F_B", covariance: "error-state covariances (attitude about the F_W axes)"}
  aphi/pom/accel:
    id: pom_accel
    type: geometry_msgs/msg/AccelStamped
    frame: world
    rate: 250
    qos: {reliability: reliable, depth: 100}
    publisher: [pom]
    subscribers: []
    lockstep: false
    units: {linear: "m/s^2 in F_W (gravity removed)", angular: "zero (not estimated)"}
  aphi/ft_bridge/contact_wrench:
    id: contact_wrench
    type: geometry_msgs/msg/WrenchStamped
    frame: surface
    rate: 250
    qos: {reliability: reliable, depth: 100}
    publisher: [ft_bridge]
    subscribers: [admittance, nmpc]
    lockstep: true
    units: {force: "N on the robot in F_S (low-passed, tared)", torque: "N m, low-passed, in F_E"}
  aphi/maneuver/desired:
    id: desired
    type: trajectory_msgs/msg/MultiDOFJointTrajectory
    frame: world
    rate: 250
    qos: {reliability: reliable, depth: 100}
    publisher: [maneuver]
    subscribers: [admittance, {node: nmpc, when: {nmpc.controller: [hybrid, impedance, admittance]}}]
    lockstep: true
    units: {joint end_effector: "m, m/s, m/s^2 in F_W; rotation = ZYX attitude reference", joint contact_force: "transform.translation = f_r in F_S (N)", time_from_start: k T_st}
  aphi/admittance/reference:
    id: reference
    type: trajectory_msgs/msg/MultiDOFJointTrajectory
    frame: world
    rate: 250
    qos: {reliability: reliable, depth: 100}
    publisher: [admittance]
    subscribers: [{node: nmpc, when: {nmpc.controller: [cascaded]}}]
    lockstep: true
    units: {same as /aphi/maneuver/desired: "p, v, a modified by the admittance (Eq. 2.27)"}
  aphi/nmpc/prediction:
    id: prediction
    type: nav_msgs/msg/Path
    frame: world
    rate: 250
    qos: {reliability: best_effort, depth: 10}
    publisher: [nmpc]
    subscribers: []
    lockstep: false
    units: {poses: "predicted end-effector pose at t_k + k T_st (m)"}
  aphi/nmpc/disturbance_estimate:
    id: disturbance_estimate
    type: geometry_msgs/msg/WrenchStamped
    frame: world
    rate: 250
    qos: {reliability: best_effort, depth: 10}
    publisher: [nmpc]
    subscribers: []
    lockstep: false
    units: {force: "N, the disturbance observer's external force on the body at its CoM in F_W (not the contact force; published only with nmpc.disturbance_observer on)", torque: "N m, its external torque, rotated into F_W"}
  aphi/pom/estimate_valid:
    id: estimate_valid
    type: std_msgs/msg/Bool
    frame: ''
    rate: event
    qos: {reliability: reliable, depth: 1, durability: transient_local}
    publisher: [pom]
    subscribers: [nmpc]
    lockstep: false
    units: {data: "pom's estimate is valid (motion capture fresh, position std within its bound); published on every change, before the odometry of that period, and latched"}
  aphi/rotorcraft/rotor_failure:
    id: rotor_failure
    type: sensor_msgs/msg/JointState
    frame: body
    rate: event
    qos: {reliability: reliable, depth: 1, durability: transient_local}
    publisher: [rotorcraft]
    subscribers: [nmpc]
    lockstep: false
    units: {stamp: "detection time", name: "the failed rotor (rotor1..rotor6)", velocity: "Hz, its measured speed at detection", position: "empty", effort: "empty"}
  aphi/nmpc/steps:
    id: nmpc_steps
    type: std_msgs/msg/Float64MultiArray
    frame: ''
    rate: 10
    qos: {reliability: reliable, depth: 50}
    publisher: [nmpc]
    subscribers: []
    lockstep: false
    units: {data: "one row per control step since the previous message, oldest first (layout.dim[0] = step, dim[1] = field); published every nmpc_node.diagnostics_every steps and when the node stops"}
    layout:
      fields: [t_s, t_solve_ms, t_lin_ms, t_qp_ms, qp_status, qp_iterations, kappa, cost, status, fallback, mode,
               u_solver_1, u_solver_2, u_solver_3, u_solver_4, u_solver_5, u_solver_6]
      units: {t_s: "s, the period t_k", t_solve_ms: ms, t_lin_ms: ms, t_qp_ms: ms, qp_status: "HPIPM status (-1: not run)",
              qp_iterations: "1", kappa: "contact mode 0 | 1", cost: "QP cost (NaN: not run)", status: "index into codes.status",
              fallback: "index into codes.fallback", mode: "index into codes.mode",
              u_solver_i: "N/s, the solver's u_0 of rotor i before the output guard (NaN: not solved)"}
      codes:
        status: [ok, qp_failed, nonfinite_input, nonfinite_reference, hold_stale_estimate, hold_invalid_estimate,
                 hold_nonfinite_estimate, nonfinite_command_blocked]
        fallback: [none, hold, second_control]
        mode: [nominal, hold, safe_retract]
  diagnostics:
    id: diagnostics
    type: diagnostic_msgs/msg/DiagnosticArray
    frame: ''
    rate: 10
    qos: {reliability: reliable, depth: 100}
    publisher: [simulator, rotorcraft, pom, ft_bridge, maneuver, nmpc]
    subscribers: []
    lockstep: false
    units: {status: "one per node, name '<node>: <what>'; values as text (ms, counts, N); for monitoring: no node takes control input from it"}
  aphi/maneuver/goal_pose:
    id: goal_pose
    type: geometry_msgs/msg/PoseStamped
    frame: world | surface
    rate: event
    qos: {reliability: reliable, depth: 10}
    publisher: []
    subscribers: [maneuver]
    lockstep: false
    units: {position: "m, tip goal in the header's frame (world or surface)", orientation: "its yaw is the yaw goal", stamp: "a goal is taken once per stamp, in the next period"}
  aphi/maneuver/force_reference:
    id: force_reference
    type: geometry_msgs/msg/WrenchStamped
    frame: surface
    rate: event
    qos: {reliability: reliable, depth: 10}
    publisher: []
    subscribers: [maneuver]
    lockstep: false
    units: {force: "N, f_r on the robot in F_S from the next period on (a push is y < 0)", torque: "unused"}
# What a 3D view needs, derived from the topics above by the recorder (aphi/tools/recorder.py,
# aphi/tools/scene.py: frames and their REP-103/105 mapping); no node of the graph publishes or
# subscribes to them.  Same fields as a topic, `from`: the topic ids they are computed from.
visualization:
  tf:
    id: tf
    type: tf2_msgs/msg/TFMessage
    frame: world
    rate: 250
    qos: {reliability: reliable, depth: 100}
    from: [truth_odometry, pom_odometry]
    units: {transforms: "world -> body (ground truth) and world -> pom/body (pom's estimate), m and unit quaternions"}
  tf_static:
    id: tf_static
    type: tf2_msgs/msg/TFMessage
    frame: world
    rate: event
    qos: {reliability: reliable, depth: 1, durability: transient_local}
    from: []
    units: {transforms: "body -> ee -> ft_sensor, body -> rotor1..rotor6, pom/body -> pom/ee, world -> surface"}
  aphi/scene/markers:
    id: markers
    type: visualization_msgs/msg/MarkerArray
    frame: world
    rate: 10
    qos: {reliability: reliable, depth: 10}
    from: [truth_odometry, contact_wrench, desired, prediction]
    units: {markers: "hub, rotors, rod and tip (frame_locked to body, rotor<i>, ee), the wall (surface), measured (red) and reference (green) contact force on the robot at the tip, 0.05 m/N, the NMPC's predicted end-effector path (blue)"}
