# Scenario impedance_slide_low_predictive: the thesis run impedance_slide_low with the contact prediction and the
# impact model on (issue 13, items 1-2); everything else as there.
# Thesis run: NMPC impedance, push-and-slide on the low-friction wall (mu = 0.1)
# Thesis: Fig. 5.8a, 5.9.  Layout: see aphi/experiments/scenario.py.
# Approach: to y = 2.3 m in 6 s, then a quintic to y = 2.55 m at t = 14 s; the tip meets the
# wall face (y = 2.5 m) at about 11.4 s at 0.047 m/s (SPEC section 3: <= 0.05 m/s near contact).
# No force reference: the force comes from pushing the reference into the wall.  After contact
# the desired y goes on to 2.5 + 4/K = 3.17 m by t = 17 s (K = 6 N/m), which gives about -4 N for
# the impedance controller (f = K (p_r,y - p_y)) and about -3 N for the cascaded one (its
# admittance K = 6 N/m moves the reference back).  Same trajectories for both (Section 5.3).
# Slide: 1 m along +x in 10 s (t = 20-30 s), then 2 s held at x = 1 m inside the slide phase;
# slide_final_error_m is read at the end of the slide phase (t = 32 s).
# contact_model.held_force, touch_push 1.0 N and impact_onset_distance 0.03 m (issue 13; why and the 20 mm it was:
# impedance_push_low_predictive.yaml), the same touch as impedance_push_low_predictive (the slide
# starts after the push); measured (seed 0): see the README table of issue 13.
/**:
  ros__parameters:
    scenario:
      name: impedance_slide_low_predictive
      description: "NMPC impedance, push-and-slide on the low-friction wall (mu = 0.1), contact prediction + impact model"
      thesis_figure: "Fig. 5.8a, 5.9"
      controller: impedance
      task: slide
      wall: low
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
        contact_prediction: true          # contact per stage from the predicted position (aphi_control/core/contact_prediction.py)
        impact_model: spring_damper       # the identified wall's collision peak in the predicted force
        contact_model:
          held_force: true                # f_c state without the collision impulse (held_force.py)
          touch_push: 1.0                 # N, least push of the impedance setpoint in contact mode (contact_prediction.py)
          impact_onset_distance: 0.03     # m, the impact row weighs only this close to the face (contact_prediction.impact_row_weight)
