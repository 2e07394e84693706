# Scenario hybrid_slide_high_predictive: hybrid_slide_high (same task, wall, seed) with the surface's
# Coulomb friction in the prediction model (issue 13 item 3, aphi_control/core/friction_model.py)
# and the thesis's Table 5.3 weights: NO position-weight override.  hybrid_slide_high needs
# Q_p = diag(0.3, 0.1, 0.3) because its model does not know the 4 N friction and its yaw torque;
# here the NMPC predicts both and plans the tilt the slide needs.
# Thesis: Fig. 5.11b, 5.13 (the controller of the thesis, extended).  Layout: aphi/experiments/scenario.py.
# With the contact prediction and the impact model (items 1-2) on as well (seed 0, estimated
# feedback): slide final error 0.117 m (friction prediction alone: 0.360 m), force RMSE 0.378 N
# (0.250 N), impact 5.95 N, 0 losses, attitude max 6.6 deg.
# Why it lags (ground truth, seed 0): during the slide the tool climbs the wall from z = 1.50 to
# 1.87 m, so the friction (4 N) points 35 deg off the slide direction (f_x -3.5 N, f_z -2.4 N).  At
# 0.1 m/s the model's friction is 80 % the measured tangential force held over the horizon
# (static weight eps^2 / (v^2 + eps^2), eps = 0.2 m/s) and 20 % Coulomb at 45 % of mu |f_n|: the
# NMPC offsets the held downward part by pushing up, which keeps the tool climbing.  A blend speed
# of its own (0.02 / 0.05 m/s) ended 0.78 / 0.41 m short (the Coulomb term alone is too weak at
# eps = 0.2 m/s); nmpc.friction_smoothing 0.06 / 0.1 m/s: 0.51 m short, 25.8 deg / 2 losses, 37.7 deg.
# The series (seed 0): the tool sticks at x = 0 until 22.7 s while the reference leaves; meanwhile
# the NMPC's push ACROSS the slide grows (measured friction f_z -0.2 -> -2.8 N at rest, f_x -3.2 N):
# the held measured friction balances any such push in the prediction, so it costs nothing and
# drifts; the tool breaks away once |f_t| = (3.4^2 + 2.7^2)^0.5 N reaches mu f_n = 4.3 N, i.e. it
# slides 38 deg up the wall, and the held friction's z part then keeps the push up.  Model
# variants measured (same run; none kept: all worse):
#   held friction projected on the reference's slide direction (the part across dropped): no climb
#     (z 1.499 m while stuck) but no breakaway until the reference stops at 29.5 s (x push 4.1-4.3 N
#     against a true normal of 4.7-6.1 N at 10-12 deg of yaw: the 0.695 m tool's friction moment):
#     0.294 m, 0.683 N, 13.5 deg;
#   held friction turned against the reference's slide direction (its magnitude kept): stuck to
#     29.5 s, 0.184 m, 0.694 N, 13.3 deg;
#   static part = the sticking reaction to the predicted tangential push of thrust and gravity,
#     smoothly saturated at mu |f_n| (the friction cone): 0.448 m, 0.592 N, 11.8 deg; as the whole
#     model (eps 1 m/s): no push at all while stuck (no gradient inside the cone), 0.512 m.
/**:
  ros__parameters:
    scenario:
      name: hybrid_slide_high_predictive
      description: "NMPC hybrid, f_r,y = -4 N push-and-slide on the high-friction wall (mu = 1), friction in the prediction, Table 5.3 weights"
      thesis_figure: "Fig. 5.11b, 5.13"
      controller: hybrid
      task: slide
      wall: high
      frame: surface               # waypoints and forces in F_S of the wall: flies against any surface
      duration: 36.0             # s
      seed: 0
      waypoints:                        # tip in F_S (origin at the surface's point, y_S into it); rest-to-rest quintics between
        times: [0.0, 6.0, 14.0, 20.0, 30.0, 32.0, 35.0]
        positions: [0.0, -2.5, 0.0,  0.0, -0.2, 0.0,  0.0, 0.05, 0.0,  0.0, 0.05, 0.0,  1.0, 0.05, 0.0,  1.0, 0.05, 0.0,  1.0, -0.2, 0.0]
        yaws_deg: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
      force_steps:                      # f_r in F_S (force on the robot; pushing is f_y < 0)
        times: [0.0, 32.0]
        forces: [0.0, -4.0, 0.0,  0.0, 0.0, 0.0]
      phases:
        names: [approach, push, slide, retract]
        times: [0.0, 11.0, 20.0, 32.0]
      overrides:
        friction_prediction: true        # Coulomb friction of the wall (mu = 1) in the model; no weight override
        contact_prediction: true          # items 1-2 too: contact per stage from the predicted position
        impact_model: spring_damper       # the identified wall's collision peak in the predicted force
