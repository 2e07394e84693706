# The nodes' own parameters, one section per node (sim.mode is read by every node but the
# maneuver).  Units, ranges and descriptions: config/schema/<section>.yaml and docs/PARAMETERS.md.
# Loaded by every node with --params-file like the other config files; each node declares only its
# sections.  Keyed /** (not by node name) so that a later /** file, such as a scenario's
# parameters, overrides these values: rcl gives a node-name key precedence over /** whatever the
# file order.
/**:
  ros__parameters:
    sim:                                # the simulator (sim.mode: every node but the maneuver)
      mode: lockstep                    # lockstep | realtime
      seed: 0
      duration: 0.0                     # s of simulated time; 0 = until stopped
      rotor_input: measured             # measured | hover
      lockstep_timeout: 5.0             # wall s (backstop: the rotorcraft holds commands after its own timeout)
      resend_after: 1.0                 # wall s without the period's speeds: re-send its batch (lockstep heal)
      real_time_factor: 1.0
      start_delay: 0.5                  # wall s after the graph is complete
      wait_for_graph: true
      wait_for_recorder: false          # the launcher sets it when it records
      graph_nodes: []                   # the nodes the start waits for; [] = every node of aphi_msgs_doc/topics.yaml
      noiseless: false
      diagnostics_every: 25             # control periods
      faults: []                        # sensor faults NAME@T[:DURATION] (aphi_faults/); empty = none
      truth_log: ""                     # npz file of the ground truth of every period, written at the end; "" = none
      realtime_warmup: 50               # control periods stepped as the chain completes them before the wall clock anchors (realtime)
    realtime:                           # every node's process in sim.mode realtime (aphi_ros/rt_setup.py)
      priority: 50                      # SCHED_FIFO priority of all the process's threads; 0 = the default scheduler
      cpu_affinity: []                  # CPUs the process may run on; [] = every CPU
      lock_memory: false                # mlockall (current and future pages)
      freeze_gc: true                   # gc.collect() + gc.freeze() once the node is built
    rotorcraft:                         # the rotorcraft node
      start_armed: true                 # start running at the hover speeds (the simulation starts in hover)
      watchdog_timeout: 0.5             # s (simulated): older commands trip the input watchdog
      ramp_down_duration: 1.0           # s: watchdog ramp from the last command to w_min
      command_timeout: 2.0              # wall s to wait for the command of an open period (then hold)
      first_command_timeout: 20.0       # wall s to wait for the very first command (controller start-up)
      diagnostics_every: 25             # periods
      rate_window: 0.1                  # s (simulated): window of the IMU and command rate watchdogs
      rate_min_fraction: 0.8            # a measured rate below this fraction of nominal is an ERROR
      failure_residual_threshold: 8.0   # Hz, |measured - expected| speed of a suspect rotor (hover is about 65 Hz)
      failure_persistence: 0.01         # s a rotor stays suspect before it is declared failed
      faults: []                        # rotor_loss@T[:DURATION] (aphi_faults/); empty = none
      fault_rotor: 0                    # 0-based rotor of rotor_loss
      fault_rotor_mode: "off"           # off (speed 0) | stuck (speed held)
    pom:                                # the pom node
      init: mocap                       # mocap | given
      initial_position: [0.0, 0.0, 0.0] # m, body CoM in F_W (init = given)
      initial_rpy_deg: [0.0, 0.0, 0.0]  # deg (init = given)
      diagnostics_every: 250            # periods
    ft_bridge:                          # the ft_bridge node
      diagnostics_every: 250            # periods
    maneuver:                           # a hover at the start position; a scenario replaces it
      times: [0.0]
      positions: [0.0, 0.0, 1.5]
      yaws: [0.0]
      force_times: [0.0]
      forces: [0.0, 0.0, 0.0]
      phase_times: [0.0]
      phase_names: [hover]
      diagnostics_every: 250            # periods
      goal_speed: 0.1                   # m/s, live goal poses (aphi/maneuver/goal_pose)
      goal_min_duration: 2.0            # s
    nmpc_node:                          # the nmpc node
      diagnostics_every: 25             # periods
      publish_prediction: true
      input_timeout: 1.5                # wall s to wait for a period's input before marking its stream down
      first_input_timeout: 15.0         # wall s, the very first period (start-up)
      faults: []                        # qp_fail / command_stall specs NAME@T[:DURATION]
      max_estimate_age: 0.02            # s (simulated): older estimates are stale
      hold_time: 0.1                    # s: hold on bad estimates before the safe retract
      max_reference_age: 0.05           # s: older reference horizons: safe retract
      max_force_age: 0.02               # s: older contact forces: safe retract, force taken as 0
      retract_distance: 0.3             # m along -y_S
      retract_time: 2.0                 # s
      validity_settle: 0.2              # s after the first step before pom's validity flag counts
