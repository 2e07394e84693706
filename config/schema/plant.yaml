# Schema of the simulated robot's departures from the controller's model (values: config/world.yaml;
# a scenario's plant: block overrides them).  Only the simulator (and the rotorcraft's ESC) use them.
plant:
  mass_scale:
    type: double
    unit: "1"
    description: Simulated mass / robot.mass (1 = the model's).
    validation: {gt: 0.0, le: 3.0}
  inertia_scale:
    type: double
    unit: "1"
    description: Simulated inertia / robot.inertia (1 = the model's).
    validation: {gt: 0.0, le: 3.0}
  com_offset_m:
    type: double_array
    unit: m
    description: Offset of the simulated CoM from the model's, in F_B (0 = the model's).
    validation: {length: 3, ge: -0.2, le: 0.2}
  thrust_coefficient_scale:
    type: double
    unit: "1"
    description: Simulated rotor thrust coefficient / robot.rotors.thrust_coefficient (1 = the model's).
    validation: {gt: 0.0, le: 3.0}
  drag_coefficient_scale:
    type: double
    unit: "1"
    description: Simulated rotor drag coefficient / robot.rotors.drag_coefficient (1 = the model's).
    validation: {gt: 0.0, le: 3.0}
  esc_time_constant_s:
    type: double
    unit: s
    description: Time constant of the simulated robot's ESC speed loop (0 = robot.esc.time_constant).
    validation: {ge: 0.0, le: 1.0}
