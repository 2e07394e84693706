# Scenario hybrid_push_low_predictive: the thesis run hybrid_push_low with the contact prediction and the
# impact model on (issue 13, items 1-2); everything else as there.
# Thesis run: NMPC hybrid, f_r,y = -4 N push on the low-friction wall (mu = 0.1)
# Thesis: Fig. 5.10a, 5.13.  Layout: see aphi/experiments/scenario.py.
# Approach: to y = 2.3 m in 6 s, then a quintic to y = 2.55 m at t = 14 s; the tip meets the
# wall face (y = 2.5 m) at about 11.4 s at 0.047 m/s (SPEC section 3: <= 0.05 m/s near contact).
# Hybrid: the y reference stays 5 cm behind the wall face, inside the mode switch's
# b = 0.15 m, so contact mode engages; the force step is used only in contact mode.
/**:
  ros__parameters:
    scenario:
      name: hybrid_push_low_predictive
      description: "NMPC hybrid, f_r,y = -4 N push on the low-friction wall (mu = 0.1), contact prediction + impact model"
      thesis_figure: "Fig. 5.10a, 5.13"
      controller: hybrid
      task: push
      wall: low
      frame: surface               # waypoints and forces in F_S of the wall: flies against any surface
      duration: 28.0             # s
      seed: 0
      waypoints:                        # tip in F_S (origin at the surface's point, y_S into it); rest-to-rest quintics between
        times: [0.0, 6.0, 14.0, 24.0, 27.0]
        positions: [0.0, -2.5, 0.0,  0.0, -0.2, 0.0,  0.0, 0.05, 0.0,  0.0, 0.05, 0.0,  0.0, -0.2, 0.0]
        yaws_deg: [0.0, 0.0, 0.0, 0.0, 0.0]
      force_steps:                      # f_r in F_S (force on the robot; pushing is f_y < 0)
        times: [0.0, 24.0]
        forces: [0.0, -4.0, 0.0,  0.0, 0.0, 0.0]
      phases:
        names: [approach, push, retract]
        times: [0.0, 11.0, 24.0]
      overrides:
        contact_prediction: true          # contact per stage from the predicted position (aphi_control/core/contact_prediction.py)
        impact_model: spring_damper       # the identified wall's collision peak in the predicted force
