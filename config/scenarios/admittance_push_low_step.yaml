# Scenario admittance_push_low_step: predictive admittance NMPC, admittance_push_low with a reference step in contact (issue 14)
# The push of admittance_push_low (contact at about 11.4 s, desired y to 3.17 m by 17 s: about 4 N at the
# admittance equilibrium K (p_d,y - y_wall)), then at t = 20 s a step of the desired y by +0.17 m in
# 0.2 s (a rest-to-rest quintic: the equilibrium goes to about 5 N), held to the end of the push.
# Settling after the step: python -m aphi.experiments.admittance_report.  Same trajectory for the
# twin (admittance_push_low_step / cascaded_push_low_step).
/**:
  ros__parameters:
    scenario:
      name: admittance_push_low_step
      description: "predictive admittance NMPC, push on the low wall with a +0.17 m reference step in contact"
      thesis_figure: "none (issue 14: the reference step)"
      controller: admittance
      task: push
      wall: low
      duration: 29.0             # s
      seed: 0
      waypoints:                        # end-effector tip in F_W; rest-to-rest quintics between
        times: [0.0, 6.0, 14.0, 17.0, 20.0, 20.2, 24.0, 28.0]
        positions: [0.0, 0.0, 1.5,  0.0, 2.3, 1.5,  0.0, 2.55, 1.5,  0.0, 3.17, 1.5,  0.0, 3.17, 1.5,  0.0, 3.34, 1.5,  0.0, 3.34, 1.5,  0.0, 2.3, 1.5]
        yaws_deg: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
      force_steps:                      # f_r in F_S (force on the robot; pushing is f_y < 0)
        times: [0.0]
        forces: [0.0, 0.0, 0.0]
      phases:
        names: [approach, push, retract]
        times: [0.0, 11.0, 24.0]
      overrides:                        # issue 14: the touch without a bounce (docs/ADMITTANCE.md, "The touchdown")
        contact_prediction: true        # contact per stage from the predicted position (aphi_control/core/contact_prediction.py)
        impact_model: spring_damper     # the identified wall's collision peak in a row of its own: the NMPC slows the tool before the touch
