# Schema of the NMPC controllers (values: config/controllers.yaml).  Format: aphi_base/schema.py.
# The choices of nmpc.controller are aphi_control.core.nmpc_config.CONTROLLERS (a test keeps them equal).
nmpc:
  controller:
    type: string
    unit: "-"
    description: The NMPC controller of the run.
    validation: {one_of: [cascaded, impedance, hybrid, admittance]}
  T_s:
    type: double
    unit: s
    description: Control period (the lockstep period of the graph).
    validation: {gt: 0.0, le: 0.1, custom: [period_multiple_of_timestep]}
  T_st:
    type: double
    unit: s
    description: Shooting interval of the horizon.
    validation: {gt: 0.0, le: 1.0, custom: [shooting_interval]}
  N:
    type: integer
    unit: "1"
    description: Number of shooting intervals (horizon N T_st).
    validation: {ge: 1, le: 200}
  rk4_substeps:
    type: integer
    unit: "1"
    description: RK4 substeps per shooting interval.
    validation: {ge: 1, le: 20}
  qp_solver:
    type: string
    unit: "-"
    description: QP solver, direct (HPIPM C API) or conic (casadi.conic('hpipm'), the baseline).
    validation: {one_of: [direct, conic]}
  qp_mode:
    type: string
    unit: "-"
    description: HPIPM mode.
    validation: {one_of: [speed_abs, speed, balance, robust]}
  qp_max_iter:
    type: integer
    unit: "1"
    description: HPIPM iteration cap.
    validation: {ge: 1, le: 1000}
  qp_tol:
    type: double
    unit: "1"
    description: HPIPM tolerance (duality measure in speed_abs mode, all residuals otherwise).
    validation: {gt: 0.0, le: 0.01}
  rate_bounds:
    type: string
    unit: "-"
    description: Thrust-rate bounds, frozen = a box on u at each stage's predicted gamma.
    validation: {one_of: [frozen]}
  shift:
    type: string
    unit: "-"
    description: Warm start, interpolate (shift the previous solution by T_s / T_st) or none.
    validation: {one_of: [interpolate, none]}
  fallback:
    type: string
    unit: "-"
    description: On a QP failure or bad input, hold (zero-order hold) or second_control.
    validation: {one_of: [hold, second_control]}
  contact_force_state:
    type: string
    unit: "-"
    description: Contact force fed to the impedance and hybrid models, full (measured 3D) or normal.
    validation: {one_of: [normal, full]}
  restart_on_switch:
    type: bool
    unit: "-"
    description: On a contact-mode switch, re-simulate the warm start with the new contact model.
  input_regularization:
    type: double
    unit: (N/s)^-2
    description: Weight on the input u = gamma_dot.
    validation: {gt: 0.0}
  tiny_weight:
    type: double
    unit: "1"
    description: Value replacing the zero weights of Tables 5.1-5.3 (in the unit of each weight).
    validation: {ge: 0.0}
  terminal_weight_scale:
    type: double
    unit: "1"
    description: Terminal weights = stage weights times this.
    validation: {ge: 0.0}
  thrust_max:
    type: double
    unit: N
    description: Upper thrust bound gamma_max used by the controller (may be below the robot's).
    validation: {gt: 0.0, le: 100.0, custom: [thrust_within_robot]}
  attitude:
    type: string
    unit: "-"
    description: Attitude in the NMPC state, euler (ZYX angles, wrapped error; the thesis) or quaternion (unit quaternion, rotation error; docs/QUATERNION.md).
    validation: {one_of: [euler, quaternion]}
  disturbance_observer:
    type: bool
    unit: "-"
    description: Estimate the external wrench that is not the measured contact wrench (wind, model error) with the momentum observer and carry it over the horizon as a constant (aphi_control/core/disturbance_observer.py; docs/DISTURBANCE_OBSERVER.md). Off reproduces the thesis.
  disturbance_observer_gain:
    type: double
    unit: 1/s
    description: Gain K of the first-order momentum observer; the estimate follows the true disturbance with the time constant 1 / K (K T_s < 1 keeps the discrete observer monotone).
    validation: {gt: 0.0, le: 100.0, custom: [observer_gain_period]}
  disturbance_observer_force_limit:
    type: double
    unit: N
    description: Bound on the norm of the estimated external force (F_W, at the CoM); an estimate beyond it is scaled back to it and counted (dob_clamped).
    validation: {gt: 0.0, le: 100.0}
  disturbance_observer_torque_limit:
    type: double
    unit: N m
    description: Bound on the norm of the estimated external torque (F_B); an estimate beyond it is scaled back to it and counted (dob_clamped).
    validation: {gt: 0.0, le: 20.0}
  disturbance_observer_start_time:
    type: double
    unit: s
    description: Simulated time from which the disturbance observer runs; before it the estimate stays zero (pom converges from its prior at start-up, and its moving velocity estimate would read as a spurious force of a few newtons).
    validation: {ge: 0.0, le: 10.0}
  weights:
    cascaded:
      position:
        type: double_array
        unit: m^-2
        description: Diagonal weight of the end-effector position error (F_W), cascaded controller (Table 5.1).
        validation: {length: 3, ge: 0.0}
      velocity:
        type: double_array
        unit: (m/s)^-2
        description: Diagonal weight of the end-effector velocity error (F_W), cascaded controller (Table 5.1).
        validation: {length: 3, ge: 0.0}
      acceleration:
        type: double_array
        unit: (m/s^2)^-2
        description: Diagonal weight of the end-effector acceleration error (F_W), cascaded controller (Table 5.1).
        validation: {length: 3, ge: 0.0}
      attitude:
        type: double_array
        unit: rad^-2
        description: Diagonal weight of the attitude (ZYX Euler) error, cascaded controller (Table 5.1).
        validation: {length: 3, ge: 0.0}
      angular_velocity:
        type: double_array
        unit: (rad/s)^-2
        description: Diagonal weight of the angular velocity error (F_B), cascaded controller (Table 5.1).
        validation: {length: 3, ge: 0.0}
      angular_acceleration:
        type: double_array
        unit: (rad/s^2)^-2
        description: Diagonal weight of the angular acceleration error (F_B), cascaded controller (Table 5.1).
        validation: {length: 3, ge: 0.0}
    admittance:
      position:
        type: double_array
        unit: m^-2
        description: Diagonal weight of the end-effector position error (F_W) to the compliant reference p_d + dp, predictive admittance controller (Table 5.1's meaning).
        validation: {length: 3, ge: 0.0}
      velocity:
        type: double_array
        unit: (m/s)^-2
        description: Diagonal weight of the end-effector velocity error (F_W) to the compliant reference p_d + dp, predictive admittance controller (Table 5.1's meaning).
        validation: {length: 3, ge: 0.0}
      acceleration:
        type: double_array
        unit: (m/s^2)^-2
        description: Diagonal weight of the end-effector acceleration error (F_W) to the compliant reference p_d + dp, predictive admittance controller (Table 5.1's meaning).
        validation: {length: 3, ge: 0.0}
      attitude:
        type: double_array
        unit: rad^-2
        description: Diagonal weight of the attitude (ZYX Euler) error, predictive admittance controller (Table 5.1's meaning).
        validation: {length: 3, ge: 0.0}
      angular_velocity:
        type: double_array
        unit: (rad/s)^-2
        description: Diagonal weight of the angular velocity error (F_B), predictive admittance controller (Table 5.1's meaning).
        validation: {length: 3, ge: 0.0}
      angular_acceleration:
        type: double_array
        unit: (rad/s^2)^-2
        description: Diagonal weight of the angular acceleration error (F_B), predictive admittance controller (Table 5.1's meaning).
        validation: {length: 3, ge: 0.0}
    impedance:
      impedance_error:
        type: double_array
        unit: N^-2
        description: Diagonal weight of the impedance error of Eq. (3.9) (F_W), impedance controller (Table 5.2).
        validation: {length: 3, ge: 0.0}
      attitude:
        type: double_array
        unit: rad^-2
        description: Diagonal weight of the attitude (ZYX Euler) error, impedance controller (Table 5.2).
        validation: {length: 3, ge: 0.0}
      angular_velocity:
        type: double_array
        unit: (rad/s)^-2
        description: Diagonal weight of the angular velocity error (F_B), impedance controller (Table 5.2).
        validation: {length: 3, ge: 0.0}
      angular_acceleration:
        type: double_array
        unit: (rad/s^2)^-2
        description: Diagonal weight of the angular acceleration error (F_B), impedance controller (Table 5.2).
        validation: {length: 3, ge: 0.0}
    hybrid:
      position:
        type: double_array
        unit: m^-2
        description: Diagonal weight of the end-effector position error (F_W), hybrid controller (Table 5.3).
        validation: {length: 3, ge: 0.0}
      velocity:
        type: double_array
        unit: (m/s)^-2
        description: Diagonal weight of the end-effector velocity error (F_W), hybrid controller (Table 5.3).
        validation: {length: 3, ge: 0.0}
      acceleration:
        type: double_array
        unit: (m/s^2)^-2
        description: Diagonal weight of the end-effector acceleration error (F_W), hybrid controller (Table 5.3).
        validation: {length: 3, ge: 0.0}
      attitude:
        type: double_array
        unit: rad^-2
        description: Diagonal weight of the attitude (ZYX Euler) error, hybrid controller (Table 5.3).
        validation: {length: 3, ge: 0.0}
      angular_velocity:
        type: double_array
        unit: (rad/s)^-2
        description: Diagonal weight of the angular velocity error (F_B), hybrid controller (Table 5.3).
        validation: {length: 3, ge: 0.0}
      angular_acceleration:
        type: double_array
        unit: (rad/s^2)^-2
        description: Diagonal weight of the angular acceleration error (F_B), hybrid controller (Table 5.3).
        validation: {length: 3, ge: 0.0}
      force:
        type: double_array
        unit: N^-2
        description: Diagonal weight of the contact force error (F_S), hybrid controller (Table 5.3).
        validation: {length: 3, ge: 0.0}
  impedance:
    mass:
      type: double_array
      unit: kg
      description: Desired impedance mass M per world axis (Eq. 3.9).
      validation: {length: 3, gt: 0.0}
    damping:
      type: double_array
      unit: N s/m
      description: Desired impedance damping D per world axis (Eq. 3.9).
      validation: {length: 3, gt: 0.0}
    stiffness:
      type: double_array
      unit: N/m
      description: Desired impedance stiffness K per world axis (Eq. 3.9).
      validation: {length: 3, ge: 0.0}
  contact_switch:
    force_threshold:
      type: double
      unit: N
      description: Contact-mode switch threshold a, contact when |f_c| > a (Section 3.4.3).
      validation: {gt: 0.0}
    normal_error_threshold:
      type: double
      unit: m
      description: Contact-mode switch threshold b, contact requires |e_n| <= b (normal position error).
      validation: {gt: 0.0}
    hysteresis:
      type: double
      unit: N
      description: Release when |f_c| < a - hysteresis (0 = the thesis rule).
      validation: {ge: 0.0, custom: [switch_hysteresis]}
  friction_prediction:
    type: bool
    unit: "-"
    description: Coulomb friction of the surface (its mu, smoothed near zero tangential velocity, with its moment about the CoM) in the impedance and hybrid prediction models (issue 13; aphi_control/core/friction_model.py). Off is the thesis model.
  friction_estimation:
    type: bool
    unit: "-"
    description: With friction_prediction, mu estimated online from the measured tangential / normal force ratio while sliding (a stage parameter appended after the 22) instead of the surface's value.
  friction_smoothing:
    type: double
    unit: m/s
    description: eps of the friction direction v_t / sqrt(|v_t|^2 + eps^2) (the force fades to zero below about this tangential speed).
    validation: {gt: 0.0, le: 1.0}
  friction_estimation_time_constant:
    type: double
    unit: s
    description: Time constant of the online mu estimate (first-order filter of |f_t| / |f_n| while sliding).
    validation: {gt: 0.0, le: 100.0}
  friction_direction:
    type: string
    unit: "-"
    description: What the predicted friction opposes, velocity (the predicted tangential tool velocity, smoothed by friction_smoothing) or intent (mu |f_n| against the motion the reference asks for from the measured position, v_r + (p_r - p) / friction_intent_time_constant, a stage parameter; aphi_control/core/friction_model.py).
    validation: {one_of: [velocity, intent]}
  friction_intent_time_constant:
    type: double
    unit: s
    description: friction_direction intent, tau of the intended velocity v_r + (p_r - p) / tau.
    validation: {gt: 0.0, le: 100.0}
  friction_intent_smoothing:
    type: double
    unit: m/s
    description: friction_direction intent, the intended speed below which the kinetic friction fades into the held (measured) tangential force.
    validation: {gt: 0.0, le: 1.0}
  friction_attitude_reference:
    type: bool
    unit: "-"
    description: friction_direction intent, the NMPC's attitude reference tilted by the least attitude change at which the static balance of the predicted normal force and kinetic friction keeps every rotor inside its bounds (aphi_control/core/friction_attitude.py); the task's reference and the metrics are unchanged.
    validation: {custom: [attitude_reference_intent]}
  interaction_constraints:
    enabled:
      type: bool
      unit: "-"
      description: Soft interaction constraints in the QP (bounds on the predicted normal force in contact mode and on the tilt; slacks with exact L1 penalties; direct QP path only). Off is the thesis OCP.
    normal_force_min:
      type: double
      unit: N
      description: Floor on the predicted normal force in contact mode ("stay in contact"; 0 = no floor).
      validation: {ge: 0.0, le: 100.0}
    normal_force_max:
      type: double
      unit: N
      description: Ceiling on the predicted normal force in contact mode (above normal_force_min).
      validation: {gt: 0.0, le: 200.0}
    tilt_max:
      type: double
      unit: deg
      description: Bound on the predicted |roll| and |pitch| (Euler attitude only; 0 = none).
      validation: {ge: 0.0, le: 60.0}
    force_l1:
      type: double
      unit: N^-1
      description: Exact (L1) penalty of a violation of a force bound, per N.
      validation: {ge: 0.0}
    force_l2:
      type: double
      unit: N^-2
      description: L2 penalty of a violation of a force bound (keeps the slack problem strictly convex).
      validation: {ge: 0.0}
    tilt_l1:
      type: double
      unit: rad^-1
      description: Exact (L1) penalty of a violation of the tilt bound, per rad.
      validation: {ge: 0.0}
    tilt_l2:
      type: double
      unit: rad^-2
      description: L2 penalty of a violation of the tilt bound.
  admittance_contact_force:
    type: string
    unit: "-"
    description: "The predictive admittance's contact force (its f_c state and its admittance), read by that controller only: measured (the F/T force) or held (the measured force with its normal push limited to the push of thrust and gravity into the surface, i.e. without the collision impulse; aphi_control/core/held_force.py)."
    validation: {one_of: [measured, held]}
  contact_prediction:
    type: bool
    unit: "-"
    description: Hybrid, impedance and admittance only. Predict contact per stage from the predicted tool position against the known surface (a smooth switch on the signed distance along y_S, aphi_control/core/contact_prediction.py) instead of the feedback contact mode of Section 3.4.3 (false = the thesis).
  impact_model:
    type: string
    unit: "-"
    description: Impact-aware contact force in the prediction, none (the thesis) or spring_damper (the identified wall's collision peak Z v_n added to the predicted normal force; needs contact_prediction).
    validation: {one_of: [none, spring_damper]}
  contact_model:
    switch_width:
      type: double
      unit: m
      description: Width of the smooth contact switch sigma(d) = 1 / (1 + exp(-(d + lead) / width)), d the signed distance beyond the face.
      validation: {gt: 0.0, le: 0.1}
    switch_lead:
      type: double
      unit: m
      description: Distance before the face at which the contact switch is 1/2.
      validation: {ge: 0.0, le: 0.2}
    stiffness:
      type: double
      unit: N/m
      description: Stiffness k of the wall as a spring-damper f_n = k pen + d pen_dot (identified, aphi identify-wall).
      validation: {gt: 0.0}
    damping:
      type: double
      unit: N s/m
      description: Damping d of the wall as a spring-damper (identified, aphi identify-wall).
      validation: {ge: 0.0}
    impact_force_allowed:
      type: double
      unit: N
      description: Predicted collision peak Z v_n (Z from the identified k, d and the tool's effective mass) below which a predicted touch costs nothing; the smooth excess enters the predicted contact force.
      validation: {ge: 0.0}
    release_distance:
      type: double
      unit: m
      description: With the contact prediction, the contact mode also comes from the measured position (at or beyond the switch's midpoint); once on, it is kept until the tool is this far before it.
      validation: {ge: 0.0, le: 0.1}
    impact_weight:
      type: double
      unit: N^-2
      description: Weight of the predicted impact force in the impedance and predictive-admittance controllers' outputs (a row of its own; the hybrid uses its force weight).
      validation: {ge: 0.0}
    held_force:
      type: bool
      unit: "-"
      description: "Impedance and hybrid only: their f_c state (and so the impedance error) takes the held contact force, the measured force with its normal push limited to the push of thrust and gravity into the surface (without the collision impulse, aphi_control/core/held_force.py); false = the measured force (the thesis)."
    touch_push:
      type: double
      unit: N
      description: "Impedance with contact_prediction only: in contact mode its setpoints are moved into the surface so that their equilibrium push is at least this where the reference is beyond the face (faded in over the first 5 mm of the reference's depth; aphi_control/core/contact_prediction.py touch_push_setpoint); 0 = off (the thesis)."
      validation: {ge: 0.0, le: 20.0}
    impact_onset_distance:
      type: double
      unit: m
      description: "Impedance with impact_model spring_damper only: its impact row weighs (impact_weight) only while the measured tool is at most this far before the face or in contact mode, 0 farther out, so the approach follows the reference until it brakes for the touch (aphi_control/core/contact_prediction.py impact_row_weight); 0 = always (the row weighs over the whole approach)."
      validation: {ge: 0.0, le: 1.0}
