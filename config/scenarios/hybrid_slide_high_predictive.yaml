# Scenario hybrid_slide_high_predictive: hybrid_slide_high (same task, wall, seed) with the surface's
# Coulomb friction in the prediction model (issue 13 item 3, aphi_control/core/friction_model.py)
# and the thesis's Table 5.3 weights: NO position-weight override.  hybrid_slide_high needs
# Q_p = diag(0.3, 0.1, 0.3) because its model does not know the 4 N friction and its yaw torque;
# here the NMPC predicts both and plans the tilt the slide needs.
# Thesis: Fig. 5.11b, 5.13 (the controller of the thesis, extended).  Layout: aphi/experiments/scenario.py.
# With the contact prediction and the impact model (items 1-2) on as well.
#
# The friction model (friction_direction: intent): mu |f_n| against the motion the reference asks
# for from the measured tool position, i = v_r + (p_r - p) / 1 s (tangential; a stage parameter, so
# no stiffness in the state), faded into the held measured force below |i| = 0.02 m/s; and the
# NMPC's attitude reference tilted by the least change at which the static balance of that
# friction keeps every rotor inside [0.82, 12.5] N (friction_attitude_reference; the task's
# reference, and the attitude metric, stay level).  Measured (seed 0, estimated feedback, `aphi run
# hybrid_slide_high_predictive`): slide final error 0.006 m, force RMSE 0.108 N, attitude max
# 6.8 deg, impact 4.33 N, 0 s out of contact after the first touch, 0 losses, 0 QP failures.
# Seeds 1 / 2: 0.002 / 0.000 m, 0.112 / 0.110 N, 7.0 / 7.0 deg, impact 8.26 / 7.34 N (today's
# tree 9.72 / 4.49 N: the touch is items 1-2's), 0 losses; truth feedback 0.002 m, 0.105 N, 6.7 deg.
# With the online mu estimate as well (friction_estimation: true): 0.008 m, 0.107 N, 6.8 deg.
# The attitude delta takes one Levenberg-Marquardt step per control step (~15 us); two steps every
# 0.1 s gave 0.005 m, 0.108 N, 6.7 deg (seeds 1 / 2: 0.003 / 0.001 m, 6.9 deg) at ~1 ms on each 25th
# control step, every 0.02 s 0.007 m, 0.107 N, 6.8 deg.
#
# Why the velocity model (friction_direction: velocity, the option's default) lagged 0.117 m
# (0.378 N, 6.6 deg): the tool stuck at x = 0 until 22.7 s while the reference left; the held
# measured friction balanced any push across the slide in the prediction, so that push cost nothing
# and drifted (measured f_z -0.2 -> -2.8 N at rest); the tool broke away 38 deg up the wall and
# climbed to z = 1.87 m.  The intent friction alone (no attitude reference): no climb (z 1.499-1.514 m),
# breakaway at 22.5 s (with the attitude reference 21.8 s, z 1.498-1.501 m), but it stops at x = 0.863 m pushing
# exactly mu f_n: 0.137 m, 0.109 N, 6.1 deg.  That lag is the cost, not the model: the slide needs a
# 6-8 deg tilt (level, the 4 N friction and its 2.8 N m moment ask rotor 3 for -4 N), which Q_eta = 1
# prices against Q_p = 0.1 over the 1 s horizon; with the attitude reference at the tilt the balance
# needs, the tilt costs nothing and the lag goes.
# Other variants measured (seed 0; none kept):
#   friction against the stage's reference velocity v_r alone (no position term): 0.104 m, 0.149 N,
#     9.7 deg; with the attitude reference 0.001 m, 0.133 N, 8.4 deg, impact 7.67 N, 16 ms out of
#     contact (the attitude balance of the held force, below);
#   attitude balance of the held measured tangential force as well (not only the kinetic friction
#     against the intent): 0.001 m, 0.133 N, 8.3 deg, but 16 ms out of contact: at rest it kept the
#     3.4 N push it came from, and when the push relaxed for the retract the tool shot along the wall
#     at 0.5 m/s and off it;
#   a tool with no intended motion held at rest in the model (the tangential acceleration selected
#     out, w_i P_t): 2 losses, 189 QP failures, 26.7 deg;
#   with the velocity model: held friction projected on the reference's slide direction 0.294 m,
#     0.683 N, 13.5 deg; turned against it (its magnitude kept) 0.184 m; the sticking reaction to the
#     predicted push saturated at mu f_n (the friction cone) 0.448 m (no gradient inside the cone);
#     nmpc.friction_smoothing 0.06 / 0.1 m/s: 0.51 m short, 25.8 deg / 2 losses, 37.7 deg.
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
        friction_direction: intent       # mu |f_n| against the motion the reference asks for (friction_model.py)
        friction_attitude_reference: true  # the NMPC's attitude reference tilted as that friction needs (friction_attitude.py)
        contact_prediction: true          # items 1-2 too: contact per stage from the predicted position
        impact_model: spring_damper       # the identified wall's collision peak in the predicted force
