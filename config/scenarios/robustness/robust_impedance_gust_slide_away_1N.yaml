# Robustness case robust_impedance_gust_slide_away_1N: impedance slide, 1 N gust away the wall during the slide.
# From impedance_slide_low (surface frame); written by the issue-12 suite (aphi campaign --suite robustness).
/**:
  ros__parameters:
    scenario:
      name: robust_impedance_gust_slide_away_1N
      description: "impedance slide, 1 N gust away the wall during the slide"
      thesis_figure: "Fig. 5.8a, 5.9"
      controller: impedance
      task: slide
      wall: low
      frame: surface               # waypoints and forces in F_S of the wall: flies against any surface
      duration: 37.0             # s
      seed: 0
      waypoints:                        # tip in F_S (origin at the surface's point, y_S into it); rest-to-rest quintics between
        times: [0.0, 6.0, 14.0, 17.0, 20.0, 30.0, 32.0, 36.0]
        positions: [0.0, -2.5, 0.0,  0.0, -0.2, 0.0,  0.0, 0.05, 0.0,  0.0, 0.67, 0.0,  0.0, 0.67, 0.0,  1.0, 0.67, 0.0,  1.0, 0.67, 0.0,  1.0, -0.2, 0.0]
        yaws_deg: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
      force_steps:                      # f_r in F_S (force on the robot; pushing is f_y < 0)
        times: [0.0]
        forces: [0.0, 0.0, 0.0]
      phases:
        names: [approach, push, slide, retract]
        times: [0.0, 11.0, 20.0, 32.0]
      disturbances:                     # on the body at the CoM, F_W (= F_S on the thesis wall)
        kinds: [gust]
        start_s: [24.0]
        duration_s: [2.0]
        forces_N: [0.0, -1.0, 0.0]
