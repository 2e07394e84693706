# The topic contract of the aphi node graph (machine-readable; test/test_graph_nodes.py compares
# it with the running graph through the rclpy graph API, and the simulator's start gate waits
# for the endpoints of every `lockstep: true` topic).
#
# Fields per topic:
#   type         ROS interface type (pkg/msg/Name)
#   frame        header.frame_id (child frame after a '->' for Odometry); '' if none
#   rate         nominal rate in simulated time (Hz, T_s = 4 ms -> 250 Hz; 'event' = on change)
#   qos          publisher QoS: reliability (reliable | best_effort), history keep_last depth,
#                durability volatile everywhere.  A reliable publisher also serves
#                best-effort subscribers (observers, recorders).
#   publisher    publishing node(s)
#   subscribers  subscribing node(s); an entry {node: X, when: {param: [values]}} only exists
#                when parameter `param` of the graph has one of the values
#   lockstep     on the deterministic lockstep path (the simulator waits for these endpoints)
#   units        field units
# Services (not topics, not in get_topic_names_and_types): /rotorcraft/start, /rotorcraft/stop
# (std_srvs/Trigger), /ft_bridge/tare (std_srvs/Trigger).
ignored: [/rosout, /parameter_events]
nodes: [simulator, rotorcraft, pom, ft_bridge, maneuver, admittance, nmpc]
topics:
  /clock:
    type: rosgraph_msgs/msg/Clock
    frame: ''
    rate: 250
    qos: {reliability: reliable, depth: 100}
    publisher: [simulator]
    subscribers: [rotorcraft, pom, ft_bridge, maneuver, admittance, nmpc]
    lockstep: true
    units: {clock: "simulated time; one message per control period T_s"}
  /aphi/sim/imu:
    type: sensor_msgs/msg/Imu
    frame: body
    rate: 1000
    qos: {reliability: reliable, depth: 100}
    publisher: [simulator]
    subscribers: [pom, rotorcraft]
    lockstep: true
    units: {linear_acceleration: "m/s^2, specific force in F_B (+g on z in level hover)", angular_velocity: "rad/s in F_B", orientation: "unused (orientation_covariance[0] = -1)"}
  /aphi/sim/mocap/pose:
    type: geometry_msgs/msg/PoseStamped
    frame: world
    rate: 100
    qos: {reliability: reliable, depth: 20}
    publisher: [simulator]
    subscribers: [pom]
    lockstep: true
    units: {position: "m, body CoM in F_W", orientation: "R_world_body", stamp: "capture time (delivered sensors.mocap.latency later)"}
  /aphi/sim/ft/wrench:
    type: geometry_msgs/msg/WrenchStamped
    frame: ee
    rate: 1000
    qos: {reliability: reliable, depth: 100}
    publisher: [simulator]
    subscribers: [ft_bridge]
    lockstep: true
    units: {force: "N acting on the tip in F_E (tared, noisy)", torque: "N m about the tip in F_E"}
  /aphi/sim/truth/odometry:
    type: nav_msgs/msg/Odometry
    frame: world -> body
    rate: 250
    qos: {reliability: best_effort, depth: 10}
    publisher: [simulator]
    subscribers: []
    lockstep: false
    units: {pose: "m and R_world_body of the CoM", twist.linear: "m/s in F_B", twist.angular: "rad/s in F_B"}
  /aphi/sim/truth/contact_wrench:
    type: geometry_msgs/msg/WrenchStamped
    frame: surface
    rate: 250
    qos: {reliability: best_effort, depth: 10}
    publisher: [simulator]
    subscribers: []
    lockstep: false
    units: {force: "N on the robot from the wall in F_S (y < 0 when pushing)", torque: "zero"}
  /aphi/rotorcraft/command:
    type: sensor_msgs/msg/JointState
    frame: body
    rate: 250
    qos: {reliability: reliable, depth: 10}
    publisher: [nmpc]
    subscribers: [rotorcraft]
    lockstep: true
    units: {name: "rotor1..rotor6", velocity: "Hz (rev/s), rotor speed command", stamp: "the control period t_k it applies from"}
  /aphi/rotorcraft/measured:
    type: sensor_msgs/msg/JointState
    frame: body
    rate: 1000
    qos: {reliability: reliable, depth: 100}
    publisher: [rotorcraft]
    subscribers: [simulator]
    lockstep: true
    units: {name: "rotor1..rotor6", velocity: "Hz (rev/s), actual speed over the physics step ending at the stamp"}
  /aphi/pom/odometry:
    type: nav_msgs/msg/Odometry
    frame: world -> body
    rate: 250
    qos: {reliability: reliable, depth: 10}
    publisher: [pom]
    subscribers: [ft_bridge, nmpc]
    lockstep: true
    units: {pose: "m and R_world_body of the CoM", twist.linear: "m/s in F_B", twist.angular: "rad/s in F_B", covariance: "error-state covariances (attitude about the F_W axes)"}
  /aphi/pom/accel:
    type: geometry_msgs/msg/AccelStamped
    frame: world
    rate: 250
    qos: {reliability: reliable, depth: 10}
    publisher: [pom]
    subscribers: []
    lockstep: false
    units: {linear: "m/s^2 in F_W (gravity removed)", angular: "zero (not estimated)"}
  /aphi/ft_bridge/contact_wrench:
    type: geometry_msgs/msg/WrenchStamped
    frame: surface
    rate: 250
    qos: {reliability: reliable, depth: 10}
    publisher: [ft_bridge]
    subscribers: [admittance, nmpc]
    lockstep: true
    units: {force: "N on the robot in F_S (low-passed, tared)", torque: "N m, low-passed, in F_E"}
  /aphi/maneuver/desired:
    type: trajectory_msgs/msg/MultiDOFJointTrajectory
    frame: world
    rate: 250
    qos: {reliability: reliable, depth: 10}
    publisher: [maneuver]
    subscribers: [admittance, {node: nmpc, when: {nmpc.controller: [hybrid, impedance]}}]
    lockstep: true
    units: {joint end_effector: "m, m/s, m/s^2 in F_W; rotation = ZYX attitude reference", joint contact_force: "transform.translation = f_r in F_S (N)", time_from_start: k T_st}
  /aphi/admittance/reference:
    type: trajectory_msgs/msg/MultiDOFJointTrajectory
    frame: world
    rate: 250
    qos: {reliability: reliable, depth: 10}
    publisher: [admittance]
    subscribers: [{node: nmpc, when: {nmpc.controller: [cascaded]}}]
    lockstep: true
    units: {same as /aphi/maneuver/desired: "p, v, a modified by the admittance (Eq. 2.27)"}
  /aphi/nmpc/prediction:
    type: nav_msgs/msg/Path
    frame: world
    rate: 250
    qos: {reliability: best_effort, depth: 10}
    publisher: [nmpc]
    subscribers: []
    lockstep: false
    units: {poses: "predicted end-effector pose at t_k + k T_st (m)"}
  /diagnostics:
    type: diagnostic_msgs/msg/DiagnosticArray
    frame: ''
    rate: 10
    qos: {reliability: reliable, depth: 10}
    publisher: [simulator, rotorcraft, pom, ft_bridge, maneuver, nmpc]
    subscribers: [nmpc]
    lockstep: false
    units: {status: "one per node, name '<node>: <what>'; values as text (ms, counts, N); nmpc reads 'pom: estimate' (validity) and 'rotorcraft: rotor failure'"}
