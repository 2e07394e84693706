# Scenario impedance_push_low_fast_predictive: impedance_push_low at a fast approach, with the contact prediction and the impact model (issue 13, items 1-2).
# Fast approach (issue 13): the quintic from y_S = -0.2 m (t = 6 s) to +0.05 m takes 2.1 s instead of
# 8 s, so the desired tip crosses the face (y_S = 0) at about 7.4 s at 0.17 m/s (0.3585 m / 2.1 s;
# the approach of the thesis author's later open-source predictive admittance code); the push
# phase starts at 7.0 s, the rest as in impedance_push_low.
# Decision (impact weight 1.0, the default 0.1): with 0.1 the impedance controller was not slowed
# enough for this approach (38.4 N, 0.72 s out of contact after the touch); 1.0 gives 4.3 N and
# 56 ms (7 QP failures).  Not the default: on the thesis approach (0.047 m/s) 1.0 made the touch
# worse (1.87 s out of contact, 68 QP failures, 21.5 deg) than 0.1 (92 ms, 0 failures).
# contact_model.held_force and touch_push 1.0 N (issue 13; why: impedance_push_low_predictive.yaml),
# the fast approach; measured (seed 0): see the README table of issue 13.
/**:
  ros__parameters:
    scenario:
      name: impedance_push_low_fast_predictive
      description: "NMPC impedance, push on the low-friction wall (mu = 0.1), fast approach (0.17 m/s at the face), contact prediction + impact model"
      thesis_figure: "Fig. 5.7a"
      controller: impedance
      task: push
      wall: low
      frame: surface               # waypoints and forces in F_S of the wall: flies against any surface
      duration: 29.0             # s
      seed: 0
      waypoints:                        # tip in F_S (origin at the surface's point, y_S into it); rest-to-rest quintics between
        times: [0.0, 6.0, 8.1, 11.1, 24.0, 28.0]
        positions: [0.0, -2.5, 0.0,  0.0, -0.2, 0.0,  0.0, 0.05, 0.0,  0.0, 0.67, 0.0,  0.0, 0.67, 0.0,  0.0, -0.2, 0.0]
        yaws_deg: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
      force_steps:                      # f_r in F_S (force on the robot; pushing is f_y < 0)
        times: [0.0]
        forces: [0.0, 0.0, 0.0]
      phases:
        names: [approach, push, retract]
        times: [0.0, 7.0, 24.0]
      overrides:
        contact_prediction: true          # contact per stage from the predicted position (aphi_control/core/contact_prediction.py)
        impact_model: spring_damper       # the identified wall's collision peak in the predicted force
        contact_model:
          held_force: true                # f_c state without the collision impulse (held_force.py)
          touch_push: 1.0                 # N, least push of the impedance setpoint in contact mode (contact_prediction.py)
          impact_weight: 1.0              # N^-2 (default 0.1), see the decision above
