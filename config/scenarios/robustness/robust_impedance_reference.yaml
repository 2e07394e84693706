# Robustness case robust_impedance_reference: impedance push-and-slide on the thesis low wall (the reference of the impedance cases).
# From impedance_slide_low (surface frame); written by the issue-12 suite (aphi campaign --suite robustness).
/**:
  ros__parameters:
    scenario:
      name: robust_impedance_reference
      description: "impedance push-and-slide on the thesis low wall (the reference of the impedance cases)"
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
