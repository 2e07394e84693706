# Schema of the nmpc node's own parameters (values: config/nodes.yaml).
nmpc_node:
  diagnostics_every:
    type: integer
    unit: "1"
    description: Diagnostics every this many control periods (and at once on every event).
    validation: {ge: 1}
  publish_prediction:
    type: bool
    unit: "-"
    description: Publish the predicted end-effector path on /aphi/nmpc/prediction.
  input_timeout:
    type: double
    unit: s
    description: Wall time to wait for a period's input before marking its stream down (lockstep).
    validation: {gt: 0.0, le: 60.0}
  first_input_timeout:
    type: double
    unit: s
    description: Wall time to wait for the inputs of the very first period (start-up).
    validation: {gt: 0.0, le: 600.0}
  faults:
    type: string_array
    unit: "-"
    description: Injected controller faults NAME@T[:DURATION] (qp_fail, command_stall); empty = none.
    validation: {custom: [fault_specs]}
  max_estimate_age:
    type: double
    unit: s
    description: An estimate older than this (simulated time) is stale, the last command is held.
    validation: {gt: 0.0, le: 1.0}
  hold_time:
    type: double
    unit: s
    description: How long the last command is held on bad estimates before the safe retract.
    validation: {gt: 0.0, le: 10.0}
  max_reference_age:
    type: double
    unit: s
    description: A reference horizon older than this is stale, safe retract at once.
    validation: {gt: 0.0, le: 10.0}
  max_force_age:
    type: double
    unit: s
    description: A contact force older than this is stale, safe retract at once with the force taken as 0.
    validation: {gt: 0.0, le: 10.0}
  retract_distance:
    type: double
    unit: m
    description: Distance of the safe retract along -y_S from the last good end-effector position.
    validation: {gt: 0.0, le: 5.0}
  retract_time:
    type: double
    unit: s
    description: Duration of the rest-to-rest safe retract.
    validation: {gt: 0.0, le: 60.0}
  validity_settle:
    type: double
    unit: s
    description: For this long after the first step an estimate flagged invalid (but fresh and finite) counts as valid (pom's start-up convergence).
    validation: {ge: 0.0, le: 10.0}
