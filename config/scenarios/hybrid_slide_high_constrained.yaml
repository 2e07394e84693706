# Scenario hybrid_slide_high_constrained: NMPC hybrid, f_r,y = -4 N push-and-slide on the high-friction wall with gamma_max = 6.1 N
# Thesis: Fig. 5.14.  Layout: see aphi/experiments/scenario.py.
# Approach: to y = 2.3 m in 6 s, then a quintic to y = 2.55 m at t = 14 s; the tip meets the
# wall face (y = 2.5 m) at about 11.4 s at 0.047 m/s (SPEC section 3: <= 0.05 m/s near contact).
# Hybrid: the y reference stays 5 cm behind the wall face, inside the mode switch's
# b = 0.15 m, so contact mode engages; the force step is used only in contact mode.
# Slide: 1 m along +x in 10 s (t = 20-30 s), then 2 s held at x = 1 m inside the slide phase;
# slide_final_error_m is read at the end of the slide phase (t = 32 s).
# Constraint response: with gamma_max = 6.1 N the -4 N push is not reachable at level attitude;
# the expected outcome is a force shortfall (reported), no bound violation, attitude held.
# What the thrust bounds [0.32, 6.1] N allow in steady state (static allocation with this G):
# a push of at most 0.79 N at level attitude (gamma_1 = gamma_4 = 6.1 N, the others 4.94 N),
# 1.84 N at -2 deg roll, 3.39 N at -5 deg; while sliding on mu = 1 at most 0.39 N level
# (0.65 N at the best tilt).
# Decision (force weight, departs from the thesis's "same weights as Section 5.4"): Q_f =
# 1e-4 N^-2 here instead of Table 5.3's 0.1.  With an unreachable force reference the
# quadratic objective has no priorities: it spreads the shortfall over the outputs by weight
# and sensitivity.  The force error answers the thrusts at once, the altitude only through a
# double integration over the 1 s horizon, so with Q_f = 0.1 the cheapest way to push harder is
# to drop: the first contact-mode plans (t = 11.7-11.9 s) reach -4 N by predicting a fall
# from 1.49 to 0.77 m and -7 deg of roll within the horizon; the robot sank to the floor five
# times (z down to 0.03 m, body on the floor; 19-20 contact losses, attitude 17.4 deg).
# Section 5.5's outcome (attitude and altitude held, gamma_1 and gamma_4 saturated, force short)
# needs the force weight far below the attitude's and the altitude's.  Measured (estimated
# feedback, controllers.yaml's weights otherwise, seeds 0 / 1 / 2):
#   Q_f = 1e-4: 0 / 0 / 0 losses, attitude max 2.2 / 2.4 / 2.3 deg, mean normal force
#               0.71 / 0.79 / 0.68 N, slide final error 2 / 4 / 5 mm;
#   Q_f = 2e-4: 0 / 2 / 3 losses, 2.0 / 5.2 / 4.8 deg;  4e-4: 8 losses, 8.4 deg (seed 0);
#   Q_f = 0.1 (Table 5.3): 19 losses, 17.0 deg (seed 0).  With Table 5.3's position weights
#   (Q_p = 0.1 I): Q_f = 1e-3: 10 losses, 7.5 deg; 0.01: fails too; 0.1: 20 losses, 17.5 deg.
# With 1e-4, seed 0: gamma_1 at 6.1 N through the push, about 0.96 N pushed (0.58 N while
# sliding), roll -0.5 deg towards the wall (the thesis reports about -2 deg), altitude within
# 13 mm; the slide's |f_c| of 0.6-0.8 N is near the switch threshold a = 0.5 N: 80 mode switches.
# Decision (position weight, departs from Table 5.3 for the slides on the mu = 1 wall): Q_p =
# diag(0.3, 0.1, 0.3), the surface-tangential x_S and z_S 3x Table 5.3's 0.1 (in contact mode
# only those are position-controlled).  Sliding on the mu = 1 wall at 4 N needs a steady tilt of
# at least 6.8 deg (the 4 N friction and its 2.8 N m yaw torque drive rotor 3 to its 0.32 N
# floor); with Q_p = 0.1 against Q_eta = 1 the NMPC stopped at (-3.7, 5.8, -1.3) deg, just short
# of it, stuck 0.15 m short in x and 0.05 m high (hybrid_slide_high final error 0.154 / 0.165 /
# 0.177 m, seeds 0 / 1 / 2); 0.3 gives 0.023 / 0.006 / 0.036 m (0.2: 0.030 / 0.055 / 0.065 m).
# The normal (y) weight acts only in free flight (the approach): 0.1, since 0.3 there raised
# the first-contact impact from 24 to 42 N; x alone at 0.3 left 0.08-0.12 m and lost contact
# 2-3 times.  Not global: as the default for every hybrid run it made the -10 N pushes of the
# Fig. 4.4 study (beyond the 7.9 N a level robot can push) lose contact far more often
# (N = 10: 1 -> 11 losses; N = 5: 0 -> 6, 32 deg), so only the high-wall slides carry it.
/**:
  ros__parameters:
    scenario:
      name: hybrid_slide_high_constrained
      description: "NMPC hybrid, f_r,y = -4 N push-and-slide on the high-friction wall with gamma_max = 6.1 N"
      thesis_figure: "Fig. 5.14"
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
        thrust_max: 6.1                   # N, < 50 % of the 13 N rotor limit (hover 5.33 N)
        weights:
          position: [0.3, 0.1, 0.3]         # m^-2, Q_p (Table 5.3: 0.1 I); see the decision above
          force: [1.0e-4, 1.0e-4, 1.0e-4]  # N^-2, Q_f (Table 5.3: 0.1); see the decision above
