# Schema of the simulator node (values: config/nodes.yaml; sim.mode is read by every node but the maneuver).
sim:
  mode:
    type: string
    unit: "-"
    description: Time mode of the graph, lockstep (deterministic) or realtime (every node reads it).
    validation: {one_of: [lockstep, realtime]}
  seed:
    type: integer
    unit: "1"
    description: Seed of the sensor noise.
    validation: {ge: 0}
  duration:
    type: double
    unit: s
    description: Simulated time of the run (0 = until stopped).
    validation: {ge: 0.0}
  rotor_input:
    type: string
    unit: "-"
    description: Rotor speeds from the rotorcraft (measured) or the hover speeds open loop (hover, no rotorcraft).
    validation: {one_of: [measured, hover]}
  lockstep_timeout:
    type: double
    unit: s
    description: Wall time without a period's rotor speeds before they are held (lockstep backstop).
    validation: {gt: 0.0}
  resend_after:
    type: double
    unit: s
    description: Wall time without a period's rotor speeds before its batch is re-sent (lockstep heal).
    validation: {gt: 0.0}
  real_time_factor:
    type: double
    unit: "1"
    description: Simulated seconds per wall second in realtime mode.
    validation: {gt: 0.0, le: 100.0}
  start_delay:
    type: double
    unit: s
    description: Wall time between a complete graph and the first period.
    validation: {ge: 0.0}
  wait_for_graph:
    type: bool
    unit: "-"
    description: Start once every lockstep topic has its documented endpoints among graph_nodes and the simulator's own endpoints are matched to theirs; every node's first message on a topic then waits until the readers the contract expects are matched (aphi_ros/matching.py).
  wait_for_recorder:
    type: bool
    unit: "-"
    description: With wait_for_graph, also wait until the recorder (node "recorder") subscribes to every topic the graph publishes and its readers are matched, so a recording starts at t = 0 (the launcher sets it on every node when it records).
  graph_nodes:
    type: string_array
    unit: "-"
    description: The nodes of the graph the start waits for; empty = every node of the topic contract.
    validation: {custom: [contract_nodes]}
  noiseless:
    type: bool
    unit: "-"
    description: Set every sensor noise to zero (exact tests).
  diagnostics_every:
    type: integer
    unit: "1"
    description: Diagnostics every this many control periods.
    validation: {ge: 1}
  faults:
    type: string_array
    unit: "-"
    description: Injected sensor faults NAME@T[:DURATION] (mocap_dropout, mocap_jump, imu_nan, ft_spike, ft_nan).
    validation: {custom: [fault_specs]}
  truth_log:
    type: string
    unit: "-"
    description: File the simulator writes the ground truth of every period to when it stops (npz; the lossless record the graph's metrics read), empty = none.
    validation: {custom: [output_file]}
  realtime_warmup:
    type: integer
    unit: "1"
    description: Realtime mode, the start - the first this many control periods are stepped as the chain completes each (the rotorcraft's speeds of the period and the nmpc's command of its start are back; at most one per wall period), so every node's first-call work is done before the wall clock anchors; then real time. A period of the warm-up not completed within lockstep_timeout (30 s for the first) stops the simulator with an error naming what did not come. 0 = anchor at t = 0.
    validation: {ge: 0, le: 100000}
