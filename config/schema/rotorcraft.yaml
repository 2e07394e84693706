# Schema of the rotorcraft node's own parameters (values: config/nodes.yaml).
rotorcraft:
  start_armed:
    type: bool
    unit: "-"
    description: Start running at the hover speeds (the simulation starts in hover).
  watchdog_timeout:
    type: double
    unit: s
    description: A command older than this (simulated time) trips the input watchdog.
    validation: {gt: 0.0}
    read_only: false
  ramp_down_duration:
    type: double
    unit: s
    description: Watchdog ramp from the last command to the idle speed, then the rotors stop.
    validation: {gt: 0.0}
    read_only: false
  command_timeout:
    type: double
    unit: s
    description: Wall time to wait for the command of an open period before holding the last one (lockstep).
    validation: {gt: 0.0}
  first_command_timeout:
    type: double
    unit: s
    description: Wall time to wait for the very first command (controller start-up).
    validation: {gt: 0.0}
  diagnostics_every:
    type: integer
    unit: "1"
    description: Diagnostics every this many control periods (and at once on every event).
    validation: {ge: 1}
  rate_window:
    type: double
    unit: s
    description: Sliding window (simulated time) of the IMU and command rate watchdogs.
    validation: {gt: 0.0, le: 10.0, custom: [rate_window]}
  rate_min_fraction:
    type: double
    unit: "1"
    description: A measured rate below this fraction of nominal puts the ESC status at ERROR.
    validation: {gt: 0.0, le: 1.0}
  failure_residual_threshold:
    type: double
    unit: Hz
    description: Rotor-failure detector, a measured speed this far from the ESC model's makes the rotor suspect.
    validation: {gt: 0.0}
  failure_persistence:
    type: double
    unit: s
    description: Rotor-failure detector, a rotor suspect this long without interruption is declared failed.
    validation: {gt: 0.0}
  faults:
    type: string_array
    unit: "-"
    description: Injected actuator fault rotor_loss@T[:DURATION] (at most one); empty = none.
    validation: {custom: [fault_specs]}
  fault_rotor:
    type: integer
    unit: "1"
    description: The rotor (0-based) that rotor_loss fails.
    validation: {ge: 0, custom: [rotor_index]}
  fault_rotor_mode:
    type: string
    unit: "-"
    description: How the rotor of rotor_loss fails, off (speed 0) or stuck (speed held).
    validation: {one_of: ["off", stuck]}
