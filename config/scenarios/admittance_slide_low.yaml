# Scenario admittance_slide_low: predictive admittance NMPC (the admittance inside the prediction), push-and-slide on the low-friction wall (mu = 0.1)
# Beside the thesis: the cascaded run of Fig. 5.5a, 5.6 with the same trajectories (issue 14).  Layout: see aphi/experiments/scenario.py.
# Approach: to y = 2.3 m in 6 s, then a quintic to y = 2.55 m at t = 14 s; the tip meets the
# wall face (y = 2.5 m) at about 11.4 s at 0.047 m/s (SPEC section 3: <= 0.05 m/s near contact).
# No force reference: the force comes from pushing the reference into the wall.  After contact
# the desired y goes on to 2.5 + 4/K = 3.17 m by t = 17 s (K = 6 N/m), which gives about -4 N for
# the impedance controller (f = K (p_r,y - p_y)) and about -3 N for the cascaded one (its
# admittance K = 6 N/m moves the reference back).  Same trajectories for both (Section 5.3).
# Slide: 1 m along +x in 10 s (t = 20-30 s), then 2 s held at x = 1 m inside the slide phase;
# slide_final_error_m is read at the end of the slide phase (t = 32 s).
/**:
  ros__parameters:
    scenario:
      name: admittance_slide_low
      description: "predictive admittance NMPC, push-and-slide on the low-friction wall (mu = 0.1)"
      thesis_figure: "none (beside the cascaded run of Fig. 5.5a, 5.6)"
      controller: admittance
      task: slide
      wall: low
      duration: 37.0             # s
      seed: 0
      waypoints:                        # end-effector tip in F_W; rest-to-rest quintics between
        times: [0.0, 6.0, 14.0, 17.0, 20.0, 30.0, 32.0, 36.0]
        positions: [0.0, 0.0, 1.5,  0.0, 2.3, 1.5,  0.0, 2.55, 1.5,  0.0, 3.17, 1.5,  0.0, 3.17, 1.5,  1.0, 3.17, 1.5,  1.0, 3.17, 1.5,  1.0, 2.3, 1.5]
        yaws_deg: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
      force_steps:                      # f_r in F_S (force on the robot; pushing is f_y < 0)
        times: [0.0]
        forces: [0.0, 0.0, 0.0]
      phases:
        names: [approach, push, slide, retract]
        times: [0.0, 11.0, 20.0, 32.0]
      overrides:                        # issue 14: the touch without a bounce (docs/ADMITTANCE.md, "The touchdown")
        contact_prediction: true        # contact per stage from the predicted position (aphi_control/core/contact_prediction.py)
        impact_model: spring_damper     # the identified wall's collision peak in a row of its own: the NMPC slows the tool before the touch
