# Robustness case robust_hybrid_incline_p15: hybrid slide on a wall inclined +15 deg (mu 0.1).
# From hybrid_slide_low (surface frame); written by the issue-12 suite (aphi campaign --suite robustness).
/**:
  ros__parameters:
    scenario:
      name: robust_hybrid_incline_p15
      description: "hybrid slide on a wall inclined +15 deg (mu 0.1)"
      thesis_figure: "Fig. 5.11a, 5.13"
      controller: hybrid
      task: slide
      wall: incline_p15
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
      feasibility:                      # aphi/push_limit.py: where the check finds the push infeasible at level
        on_infeasible: limit_push       # attitude on this surface, push at push_margin of its largest feasible push
        push_margin: 0.8
