# Scenario hybrid_push_f10_n10: NMPC hybrid, -10 N push, N = 10, T_st = 0.1 s
# Thesis: Fig. 4.4a, 4.4b.  Layout: see aphi/experiments/scenario.py.
# Approach: to y = 2.3 m in 6 s, then a quintic to y = 2.55 m at t = 14 s; the tip meets the
# wall face (y = 2.5 m) at about 11.4 s at 0.047 m/s (SPEC section 3: <= 0.05 m/s near contact).
# Hybrid: the y reference stays 5 cm behind the wall face, inside the mode switch's
# b = 0.15 m, so contact mode engages; the force step is used only in contact mode.
# Fig. 4.4 study: a -10 N step.  SPEC section 2: a 10 N push needs a roll of at least 4.3 deg towards
# the wall (7.9 N at level attitude); the Table 5.3 attitude weight resists, so a shortfall is expected.
/**:
  ros__parameters:
    scenario:
      name: hybrid_push_f10_n10
      description: "NMPC hybrid, -10 N push, N = 10, T_st = 0.1 s"
      thesis_figure: "Fig. 4.4a, 4.4b"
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
        forces: [0.0, -10.0, 0.0,  0.0, 0.0, 0.0]
      phases:
        names: [approach, push, retract]
        times: [0.0, 11.0, 24.0]
      overrides:
        N: 10
        T_st: 0.1                        # s
