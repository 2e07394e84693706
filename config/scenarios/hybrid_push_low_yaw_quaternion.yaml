# Scenario hybrid_push_low_yaw_quaternion: NMPC hybrid with quaternion attitude, a 210 deg yaw turn through
# yaw = +-180 deg while approaching the low wall, then the f_r,y = -4 N push of hybrid_push_low.
# Issue 14 (beside the thesis; the twin hybrid_push_low_yaw_euler flies the same run with the other attitude).
# Start: tip at (0, 0, 1.5) m with the tool (+y_B) pointing away from the wall (yaw = -150 deg: the
# wall behind the start).  Approach: to y = 2.3 m in 6 s while the yaw reference goes -150 -> -360 deg
# (= 0, tool to the wall) on the same quintic, through -180 = +180 deg at about 1.7 s (peak yaw rate
# 66 deg/s); the estimate's yaw wraps there, the reference does not.  Then hybrid_push_low's quintic
# to y = 2.55 m at t = 14 s, the tip meets the wall face at about 11.4 s at 0.047 m/s.
/**:
  ros__parameters:
    scenario:
      name: hybrid_push_low_yaw_quaternion
      description: "NMPC hybrid (quaternion attitude), 210 deg yaw turn through +-180 deg on the approach, f_r,y = -4 N push on the low wall"
      thesis_figure: "none (issue 14: the yaw manoeuvre)"
      controller: hybrid
      task: push
      wall: low
      duration: 28.0             # s
      seed: 0
      waypoints:                        # end-effector tip in F_W; rest-to-rest quintics between
        times: [0.0, 6.0, 14.0, 24.0, 27.0]
        positions: [0.0, 0.0, 1.5,  0.0, 2.3, 1.5,  0.0, 2.55, 1.5,  0.0, 2.55, 1.5,  0.0, 2.3, 1.5]
        yaws_deg: [-150.0, -360.0, -360.0, -360.0, -360.0]
      force_steps:                      # f_r in F_S (force on the robot; pushing is f_y < 0)
        times: [0.0, 24.0]
        forces: [0.0, -4.0, 0.0,  0.0, 0.0, 0.0]
      phases:
        names: [approach, push, retract]
        times: [0.0, 11.0, 24.0]
      overrides:
        attitude: quaternion
    world:
      start_yaw_deg: -150.0             # deg, the tool pointing away from the wall
