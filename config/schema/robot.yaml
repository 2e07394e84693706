# Schema of the robot parameters (values: config/robot.yaml).  Format: aphi_base/schema.py.
robot:
  mass:
    type: double
    unit: kg
    description: Total mass m, the end-effector tip included.
    validation: {gt: 0.0}
  inertia:
    type: double_array
    unit: kg m^2
    description: Inertia J about the CoM in F_B, row-major 3x3.
    validation: {length: 9, custom: [inertia_spd]}
  gravity:
    type: double
    unit: m/s^2
    description: Gravitational acceleration g, acting along -z_W.
    validation: {gt: 0.0}
  rotors:
    count:
      type: integer
      unit: "1"
      description: Number of rotors n (the model library covers the fixed-tilt hexarotor only).
      validation: {one_of: [6]}
    arm_length:
      type: double
      unit: m
      description: Distance from the CoM to each rotor centre.
      validation: {gt: 0.0}
    arm_angles_deg:
      type: double_array
      unit: deg
      description: Arm direction psi_i of rotor i in F_B, a_i = [cos psi_i, sin psi_i, 0]; one per rotor.
      validation: {length: 6}
    tilt_deg:
      type: double
      unit: deg
      description: Tilt angle alpha of the thrust axes, d_i = cos(s_i alpha) e3 + sin(s_i alpha) (a_i x e3).
      validation: {ge: -89.0, le: 89.0}
    tilt_signs:
      type: integer_array
      unit: "1"
      description: Tilt sign s_i of rotor i; one per rotor.
      validation: {length: 6, one_of: [-1, 1]}
    spin_signs:
      type: integer_array
      unit: "1"
      description: Spin sign beta_i of rotor i (-1 counter-clockwise, Eq. 2.15); one per rotor.
      validation: {length: 6, one_of: [-1, 1]}
    thrust_coefficient:
      type: double
      unit: N/Hz^2
      description: Thrust coefficient c_f, thrust gamma = c_f w^2 with w in Hz.
      validation: {gt: 0.0}
    drag_coefficient:
      type: double
      unit: N m/Hz^2
      description: Drag coefficient c_d, the literal Table 4.1 value (kept for reference).
      validation: {gt: 0.0}
    thrust_to_drag:
      type: double
      unit: m
      description: Drag torque to thrust ratio c_t used in the wrench map G (Eq. 2.19).
      validation: {gt: 0.0}
    thrust_min:
      type: double
      unit: N
      description: Lower thrust bound per rotor.
      validation: {ge: 0.0, custom: [thrust_limits]}
    thrust_max:
      type: double
      unit: N
      description: Upper thrust bound per rotor.
      validation: {gt: 0.0, custom: [thrust_limits]}
  rotor_rate:
    speed_ref:
      type: double
      unit: Hz
      description: Reference speed w_max of the rotor acceleration bounds dw_max(w), dw_min(w).
      validation: {gt: 0.0}
    accel_max_at_zero:
      type: double
      unit: Hz/s
      description: Rotor acceleration bound at w = 0.
      validation: {gt: 0.0}
    accel_max_slope:
      type: double
      unit: Hz/s
      description: Decrease of the acceleration bound from w = 0 to w = speed_ref.
      validation: {custom: [rotor_rate_bounds]}
    decel_max_at_zero:
      type: double
      unit: Hz/s
      description: Rotor deceleration bound magnitude at w = 0.
      validation: {gt: 0.0}
    decel_max_slope:
      type: double
      unit: Hz/s
      description: Increase of the deceleration bound magnitude from w = 0 to w = speed_ref.
      validation: {custom: [rotor_rate_bounds]}
  esc:
    time_constant:
      type: double
      unit: s
      description: First-order time constant of the ESC speed loop (simulation only).
      validation: {gt: 0.0}
    soft_start_duration:
      type: double
      unit: s
      description: Duration of the rotorcraft start ramp from rest to the idle speed.
      validation: {gt: 0.0}
  end_effector:
    offset:
      type: double_array
      unit: m
      description: Tip position o_BE in F_B (the rigid rod along +y_B).
      validation: {length: 3}
    tip_mass:
      type: double
      unit: kg
      description: Mass of the tip beyond the F/T sensor (part of robot.mass).
      validation: {gt: 0.0, custom: [tip_mass]}
    tip_radius:
      type: double
      unit: m
      description: Radius of the spherical tip geom.
      validation: {gt: 0.0}
