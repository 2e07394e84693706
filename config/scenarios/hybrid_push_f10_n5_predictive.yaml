# Scenario hybrid_push_f10_n5_predictive: hybrid_push_f10_n5 (the -10 N study of Fig. 4.4, same task, wall, seed, N, T_st)
# with the soft interaction constraints (issue 13 item 4, aphi_control/core/interaction_constraints.py):
# the predicted normal force in contact mode bounded to [5, 13] N (slacks with L1 penalties, so the
# QP never becomes infeasible).  Tuning measured on N = 10 (seed 0, estimated feedback; thesis run:
# 1 loss, overshoot 3.2 N, RMSE 3.3 N): [8, 12] N with L1 10 / N flipped the robot (1728 rejected
# iterates: at the 24 N touchdown the penalty drove implausible steps); [8, 12] at 1 / N: 3 losses,
# overshoot 58 N; [3, 14] at 1 / N: 7 losses; [5, 13] at 0.3 / N: 3 losses, overshoot 8.8 N, RMSE 3.4 N.  Layout: aphi/experiments/scenario.py.
/**:
  ros__parameters:
    scenario:
      name: hybrid_push_f10_n5_predictive
      description: "NMPC hybrid, -10 N push, N = 5, T_st = 0.1 s, soft interaction constraints"
      thesis_figure: "Fig. 4.4b"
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
        N: 5
        T_st: 0.1                        # s
        interaction_constraints:         # soft bounds on the predicted normal force in contact mode (issue 13 item 4)
          enabled: true
          normal_force_min: 5.0          # N: stay in contact (half the task)
          normal_force_max: 13.0         # N: 3 N above the task
          force_l1: 0.3                  # N^-1 (config 1.0); see below
