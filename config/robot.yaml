# FiberThex, the fully-actuated hexarotor of the thesis (Table 4.1) with the SPEC section 2
# decisions.  SI units unless a key says otherwise; rotor speeds in Hz (revolutions per second).
/**:
  ros__parameters:
    robot:
      mass: 3.061                       # kg, m
      # Inertia J about the CoM in F_B (principal axes), row-major 3x3, kg m^2.
      inertia: [0.115, 0.0, 0.0,
                0.0, 0.114, 0.0,
                0.0, 0.0, 0.194]
      gravity: 9.81                     # m/s^2, g
      rotors:
        count: 6
        arm_length: 0.38998             # m, CoM to rotor i
        arm_angles_deg: [0.0, 60.0, 120.0, 180.0, 240.0, 300.0]   # psi_i, arm i along [cos, sin, 0]
        tilt_deg: 20.0                  # alpha: thrust axis d_i = cos(s_i a) e3 + sin(s_i a) (a_i x e3)
        tilt_signs: [-1, 1, -1, 1, -1, 1]      # s_i: rotors 1 and 4 lean towards +y_B
        spin_signs: [-1, 1, -1, 1, -1, 1]      # beta_i: -1 counter-clockwise (Eq. 2.15)
        thrust_coefficient: 12.5e-4     # N/Hz^2, c_f: gamma = c_f w^2
        # Table 4.1 lists "c_t = 2.338e-5 m".  Read with the mrsim convention it is the drag
        # coefficient c_d (N m/Hz^2); the thrust-to-drag ratio of Eq. (2.15) is then
        # c_t = c_d / c_f = 0.0187 m (SPEC section 2, decision "drag torque").  Both kept.
        drag_coefficient: 2.338e-5      # N m/Hz^2, c_d (the literal Table 4.1 number)
        thrust_to_drag: 0.0187          # m, c_t used in G (Eq. 2.19)
        thrust_min: 0.32                # N, lower thrust bound (16 Hz)
        thrust_max: 13.0                # N, upper thrust bound (102 Hz)
      # Rotor acceleration bounds (SPEC decision "rotor rate limits"), w in Hz:
      #   dw_max(w) = accel_max_at_zero - accel_max_slope * w / speed_ref      (Hz/s)
      #   dw_min(w) = -(decel_max_at_zero + decel_max_slope * w / speed_ref)   (Hz/s)
      rotor_rate:
        speed_ref: 102.0                # Hz, w_max of the formula
        accel_max_at_zero: 250.0        # Hz/s
        accel_max_slope: 100.0          # Hz/s
        decel_max_at_zero: 100.0        # Hz/s
        decel_max_slope: 150.0          # Hz/s
      esc:
        time_constant: 0.02             # s, first-order speed loop (simulation only)
        soft_start_duration: 2.0        # s, rotorcraft start ramp from 0 to the idle speed
      end_effector:
        offset: [0.0, 0.695, 0.0]       # m, o_BE: rigid rod along +y_B, tip in F_B
        tip_mass: 0.02                  # kg, the sensing tip beyond the F/T sensor (part of mass)
        tip_radius: 0.01                # m, radius of the spherical tip geom
