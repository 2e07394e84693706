# Scenario hybrid_push_f10_n10_tst005_predictive: hybrid_push_f10_n10_tst005 (the -10 N study of Fig. 4.4, same task, wall, seed, N, T_st)
# with the soft interaction constraints (issue 13 item 4, aphi_control/core/interaction_constraints.py):
# the predicted normal force in contact mode bounded to [8, 12] N (slacks with exact L1 penalties,
# so the QP never becomes infeasible).  Layout: aphi/experiments/scenario.py.
/**:
  ros__parameters:
    scenario:
      name: hybrid_push_f10_n10_tst005_predictive
      description: "NMPC hybrid, -10 N push, N = 10, T_st = 0.05 s, soft interaction constraints"
      thesis_figure: "Fig. 4.4a"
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
        T_st: 0.05                       # s
        interaction_constraints:         # soft bounds on the predicted normal force in contact mode (issue 13 item 4)
          enabled: true
          normal_force_min: 8.0          # N: stay in contact, at most 2 N below the 10 N task
          normal_force_max: 12.0         # N: the overshoot target (10 N + 2 N)
