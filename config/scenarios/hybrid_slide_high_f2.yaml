# Scenario hybrid_slide_high_f2: NMPC hybrid, f_r,y = -2 N push-and-slide on the high-friction wall
# Thesis: Fig. 5.12b.  Layout: see aphi/experiments/scenario.py.
# Approach: to y = 2.3 m in 6 s, then a quintic to y = 2.55 m at t = 14 s; the tip meets the
# wall face (y = 2.5 m) at about 11.4 s at 0.047 m/s (SPEC section 3: <= 0.05 m/s near contact).
# Hybrid: the y reference stays 5 cm behind the wall face, inside the mode switch's
# b = 0.15 m, so contact mode engages; the force step is used only in contact mode.
# Slide: 1 m along +x in 10 s (t = 20-30 s), then 2 s held at x = 1 m inside the slide phase;
# slide_final_error_m is read at the end of the slide phase (t = 32 s).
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
      name: hybrid_slide_high_f2
      description: "NMPC hybrid, f_r,y = -2 N push-and-slide on the high-friction wall"
      thesis_figure: "Fig. 5.12b"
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
        forces: [0.0, -2.0, 0.0,  0.0, 0.0, 0.0]
      phases:
        names: [approach, push, slide, retract]
        times: [0.0, 11.0, 20.0, 32.0]
      overrides:
        weights:
          position: [0.3, 0.1, 0.3]         # m^-2, Q_p (Table 5.3: 0.1 I); see the decision above
