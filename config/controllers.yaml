# The three NMPC controllers (SPEC section 4) and the admittance outer loop.
# Weights: Tables 5.1-5.3 of the thesis.  Zero weights of the tables are replaced by
# `tiny_weight`, and `input_regularization` weighs u = gamma_dot, as SPEC section 4 allows;
# both values are documented in the README.
/**:
  ros__parameters:
    nmpc:
      controller: hybrid                # cascaded | impedance | hybrid | admittance
      T_s: 0.004                        # s, control period (250 Hz)
      T_st: 0.1                         # s, shooting interval
      N: 10                             # shooting intervals (horizon N T_st = 1 s)
      rk4_substeps: 1                   # RK4 substeps per T_st (1 and 2 gave the same closed loop; 1 halves the linearisation)
      qp_solver: direct                 # direct (HPIPM C API) | conic (casadi.conic('hpipm'), baseline)
      qp_mode: speed_abs                # HPIPM mode: speed_abs | speed | balance | robust
      qp_max_iter: 50
      qp_tol: 1.0e-8
      rate_bounds: frozen               # frozen: thrust-rate box at each stage's predicted gamma
      shift: interpolate                # warm start: interpolate by T_s / T_st | none
      fallback: hold                    # on QP failure / bad input: hold | second_control
      contact_force_state: full         # f_c state: full (measured 3D force: the friction acts as a known disturbance) | normal
      restart_on_switch: true           # re-simulate the warm start with the new contact mode
      input_regularization: 1.0e-6      # weight on u = gamma_dot ((N/s)^-2)
      tiny_weight: 1.0e-6               # replaces the zero weights of Tables 5.1-5.3
      terminal_weight_scale: 1.0        # terminal weights = stage weights * this
      thrust_max: 13.0                  # N, upper thrust bound used by the controller
      attitude: euler                   # euler (ZYX angles, the thesis) | quaternion (unit quaternion, docs/QUATERNION.md)
      friction_prediction: false        # issue 13: Coulomb friction of the surface in the impedance/hybrid prediction
      friction_estimation: false        # ... with mu estimated online from |f_t| / |f_n| while sliding
      friction_smoothing: 0.2           # m/s, eps of v_t / sqrt(|v_t|^2 + eps^2); >= 0.06 for RK4 at T_st = 0.1 s (friction_model.py)
      friction_estimation_time_constant: 0.5   # s, first-order filter of the mu estimate
      friction_direction: velocity      # velocity | intent: what the predicted friction opposes (friction_model.py)
      friction_intent_time_constant: 1.0       # s, intent: i = v_r + (p_r - p) / tau
      friction_intent_smoothing: 0.02   # m/s, intent: below this |i_t| the kinetic friction fades into the held one
      friction_attitude_reference: false       # intent: the NMPC's attitude reference tilted as the friction needs (friction_attitude.py)
      interaction_constraints:          # issue 13: soft bounds in the QP (direct path); per scenario (overrides)
        enabled: false
        normal_force_min: 1.0           # N, floor on the predicted normal force in contact mode ("stay in contact")
        normal_force_max: 20.0          # N, ceiling
        tilt_max: 0.0                   # deg, bound on |roll|, |pitch| (0 = none)
        force_l1: 1.0                   # N^-1, exact (L1) penalty
        force_l2: 0.1                   # N^-2
        tilt_l1: 10.0                   # rad^-1
        tilt_l2: 1.0                    # rad^-2
      disturbance_observer: false       # true: momentum observer of the external wrench, carried over the horizon (docs/DISTURBANCE_OBSERVER.md)
      disturbance_observer_gain: 10.0   # 1/s, K: time constant 1 / K (the trade-off measured in docs/DISTURBANCE_OBSERVER.md)
      disturbance_observer_force_limit: 10.0   # N, bound on |d_force| (counted when reached)
      disturbance_observer_torque_limit: 2.0   # N m, bound on |d_torque| (counted when reached)
      disturbance_observer_start_time: 0.5     # s, sim time from which it runs (pom converges before)
      weights:
        cascaded:                       # Table 5.1
          position: [0.1, 0.1, 0.1]
          velocity: [0.01, 0.01, 0.01]
          acceleration: [0.0, 0.0, 0.0]
          attitude: [1.0, 1.0, 1.0]
          angular_velocity: [0.01, 0.01, 0.01]
          angular_acceleration: [0.0, 0.0, 0.0]
        admittance:                     # predictive admittance: Table 5.1's groups against p_d + dp
          position: [0.1, 0.1, 0.1]
          velocity: [0.01, 0.01, 0.01]
          acceleration: [0.0, 0.0, 0.0]
          attitude: [1.0, 1.0, 1.0]
          angular_velocity: [0.01, 0.01, 0.01]
          angular_acceleration: [0.0, 0.0, 0.0]
        impedance:                      # Table 5.2
          impedance_error: [0.1, 0.1, 0.1]
          attitude: [1.0, 1.0, 1.0]
          angular_velocity: [0.01, 0.01, 0.01]
          angular_acceleration: [0.0, 0.0, 0.0]
        hybrid:                         # Table 5.3 (the mu = 1 slides override position: config/scenarios/hybrid_slide_high*.yaml)
          position: [0.1, 0.1, 0.1]
          velocity: [0.01, 0.01, 0.01]
          acceleration: [0.0, 0.0, 0.0]
          attitude: [1.0, 1.0, 1.0]
          angular_velocity: [0.01, 0.01, 0.01]
          angular_acceleration: [0.0, 0.0, 0.0]
          force: [0.1, 0.1, 0.1]
      impedance:                        # desired impedance of Eq. (3.9), Section 5.2
        mass: [1.5, 1.5, 1.5]           # kg
        damping: [10.0, 10.0, 10.0]     # N s/m
        stiffness: [6.0, 6.0, 6.0]      # N/m
      contact_switch:                   # Section 3.4.3
        force_threshold: 0.5            # N, a: contact when |f_c| > a ...
        normal_error_threshold: 0.15    # m, b: ... and |e_n| <= b
        hysteresis: 0.0                 # N, release when |f_c| < a - hysteresis (0 = thesis rule)
      admittance_contact_force: held    # predictive admittance only: measured | held (without the collision impulse, docs/ADMITTANCE.md)
      contact_prediction: false         # hybrid/impedance/admittance: contact per stage from the predicted position (issue 13); false = Section 3.4.3
      impact_model: none                # none | spring_damper (the identified wall's collision in the predicted force; needs contact_prediction)
      contact_model:                    # aphi_control/core/contact_prediction.py
        switch_width: 0.0002            # m, sigma(d) = 1 / (1 + exp(-(d + lead) / width))
        switch_lead: 0.0002             # m, sigma = 1/2 this far before the face
        release_distance: 0.002         # m, the contact mode of the measured position is kept until this far before the face
        impact_weight: 0.1              # N^-2, the impact row of impedance and admittance (the hybrid's: its force weight); 1.0 on the fast approach (its scenario)
        impact_force_allowed: 6.25      # N, predicted impact peak Z v_n that costs nothing (the excess enters the force output)
        held_force: false               # impedance/hybrid: f_c state without the collision impulse (held_force.py); false = measured
        touch_push: 0.0                 # N, impedance: least push of its setpoint in contact mode (0 = off; contact_prediction.py)
        impact_onset_distance: 0.0      # m, impedance: its impact row weighs only this close to the face (0 = always)
        # the simulated wall (config/world.yaml contact solref [0.005, 1], solimp [0.95 0.99 0.001 0.5 2])
        # as f_n = k pen + d pen_dot: `aphi identify-wall` (aphi_sim/core/wall_identification.py), low wall
        stiffness: 131074.0             # N/m, k
        damping: 853.2                  # N s/m, d
    admittance:                         # outer loop of the cascaded controller, Eq. (3.1)-(3.2); also the
                                        # admittance inside the predictive-admittance NMPC (nmpc.controller: admittance)
      mass: [1.5, 1.5, 1.5]             # kg, M
      damping: [10.0, 10.0, 10.0]       # N s/m, D
      stiffness: [6.0, 6.0, 6.0]        # N/m, K
