# Scenario hybrid_push_f10_n5_predictive: hybrid_push_f10_n5 (the -10 N study of Fig. 4.4, same task, wall, seed, N, T_st)
# with the soft interaction constraints (issue 13 item 4, aphi_control/core/interaction_constraints.py):
# the predicted normal force in contact mode bounded to [5, 13] N (slacks with L1 penalties, so the
# QP never becomes infeasible; the floor min(5 N, the task's push now): off in the retract), and
# two damping weights of the vertical and rotational motion over Table 5.3's.
# Why the weights (ground truth of the thesis-weight runs, seed 0): the 10 N push needs a 4-6 deg
# roll towards the wall with rotors at the 13 N bound (7.9 N at level), which trades normal force
# against vertical force; with Table 5.3's Q_v,z = 0.01 and Q_p,z = 0.1 against Q_f = 0.1 the
# NMPC let the tool slide +-0.1 m up and down the wall at up to 0.8 m/s (friction saturated) while
# the roll swung -10..+3 deg: the +-2-4 N, ~1 s oscillation.  Bounds on the force alone cannot
# remove it (3 / 4 / 0 / 3 losses with [5, 13] N).  Q_v,z = 1 alone settles N = 10, 5, 15
# (RMSE 0.35-0.50 N) but not T_st = 0.05 s (its 0.5 s horizon let the roll reach -20 deg: 12
# losses); with Q_omega = 0.3 all four settle (measured: README, the -10 N study rows).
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
        weights:                         # over Table 5.3 (see above)
          velocity: [0.01, 0.01, 1.0]    # (m/s)^-2: the vertical motion damped (Table 5.3: 0.01)
          angular_velocity: [0.3, 0.3, 0.3]  # (rad/s)^-2 (Table 5.3: 0.01)
        N: 5
        T_st: 0.1                        # s
        interaction_constraints:         # soft bounds on the predicted normal force in contact mode (issue 13 item 4)
          enabled: true
          normal_force_min: 5.0          # N: stay in contact (half the task)
          normal_force_max: 13.0         # N: 3 N above the task
          force_l1: 0.3                  # N^-1 (config 1.0)
