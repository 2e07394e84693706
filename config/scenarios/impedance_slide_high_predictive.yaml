# Scenario impedance_slide_high_predictive: impedance_slide_high (same task, wall, seed, weights) with
# the surface's Coulomb friction in the prediction model (issue 13 item 3,
# aphi_control/core/friction_model.py).  Thesis: Fig. 5.8b, 5.9 (extended).  Layout: aphi/experiments/scenario.py.
# With the contact prediction and the impact model (items 1-2) on as well (seed 0): impact 3.2 N,
# 0 losses, slide final error 0.861 m (friction prediction alone: 0.859 m).
# Not here: contact_model.held_force / touch_push (impedance_push_low_predictive.yaml).  Measured
# with them (seed 0): 0 ms out of contact at the touch, but the tool then breaks away on the mu = 1
# wall at 25.6 s and tumbles (5 losses, 54.8 deg; held_force alone 7 losses, 59.4 deg; touch_push
# alone 3 losses, 34.4 deg, 0.122 m), where without them it never breaks away (0.861 m, 0 losses).
/**:
  ros__parameters:
    scenario:
      name: impedance_slide_high_predictive
      description: "NMPC impedance, push-and-slide on the high-friction wall (mu = 1), friction in the prediction"
      thesis_figure: "Fig. 5.8b, 5.9"
      controller: impedance
      task: slide
      wall: high
      frame: surface               # waypoints and forces in F_S of the wall: flies against any surface
      duration: 37.0             # s
      seed: 0
      waypoints:                        # tip in F_S (origin at the surface's point, y_S into it); rest-to-rest quintics between
        times: [0.0, 6.0, 14.0, 17.0, 20.0, 30.0, 32.0, 36.0]
        positions: [0.0, -2.5, 0.0,  0.0, -0.2, 0.0,  0.0, 0.05, 0.0,  0.0, 0.67, 0.0,  0.0, 0.67, 0.0,  1.0, 0.67, 0.0,  1.0, 0.67, 0.0,  1.0, -0.2, 0.0]
        yaws_deg: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
      force_steps:                      # f_r in F_S (force on the robot; pushing is f_y < 0)
        times: [0.0]
        forces: [0.0, 0.0, 0.0]
      phases:
        names: [approach, push, slide, retract]
        times: [0.0, 11.0, 20.0, 32.0]
      overrides:
        friction_prediction: true        # Coulomb friction of the wall (mu = 1) in the model
        contact_prediction: true          # items 1-2 too: contact per stage from the predicted position
        impact_model: spring_damper       # the identified wall's collision peak in the predicted force
