# The world: start pose, the surfaces and the contact settings (SPEC section 3).
/**:
  ros__parameters:
    world:
      wall: low                         # the surface this run pushes on (a key of world.surfaces)
      start_position: [0.0, 0.0, 1.5]   # m, end-effector position at t = 0 (hover; world-frame tasks)
      start_yaw_deg: 0.0                # deg
      default_extent: [20.0, 6.0]       # m, face size along x_S, z_S of a surface without its own extent
      surfaces:                         # planar surfaces; R_S = [x_S y_S z_S] follows from normal, tangent
        low:                            # the thesis wall face y_W = 2.5 m, low friction
          point: [0.0, 2.5, 1.5]        # m, F_W, a point on the face (origin of surface-frame tasks)
          normal: [0.0, 1.0, 0.0]       # unit, F_W, from free space into the surface (y_S, the push)
          tangent: [1.0, 0.0, 0.0]      # F_W, fixes x_S (its part orthogonal to the normal)
          friction: 0.1                 # Coulomb coefficient mu
        high:                           # the same face, high friction
          point: [0.0, 2.5, 1.5]
          normal: [0.0, 1.0, 0.0]
          tangent: [1.0, 0.0, 0.0]
          friction: 1.0
        heading_30:                    # vertical, normal 30 deg from +y_W (mu of low)
          point: [-1.2499999999999998, 2.165063509461097, 1.5]
          normal: [-0.4999999999999999, 0.8660254037844387, 0.0]
          tangent: [0.8660254037844387, 0.4999999999999999, 0.0]
          friction: 0.1
        heading_90:                    # vertical, normal -x_W
          point: [-2.5, 0.0, 1.5]
          normal: [-1.0, 0.0, 0.0]
          tangent: [0.0, 1.0, 0.0]
          friction: 0.1
        heading_180:                   # vertical, normal -y_W
          point: [0.0, -2.5, 1.5]
          normal: [0.0, -1.0, 0.0]
          tangent: [-1.0, 0.0, 0.0]
          friction: 0.1
        heading_m135:                  # vertical, normal 135 deg from +y_W the other way
          point: [1.7677669529663689, -1.7677669529663687, 1.5]
          normal: [0.7071067811865476, -0.7071067811865475, 0.0]
          tangent: [-0.7071067811865475, -0.7071067811865476, 0.0]
          friction: 0.1
        incline_p15:                   # leaning back 15 deg (the face looks up)
          point: [0.0, 2.5, 1.5]
          normal: [0.0, 0.9659258262890683, -0.2588190451025207]
          tangent: [1.0, 0.0, 0.0]
          friction: 0.1
        incline_m15:                   # overhanging 15 deg (the face looks down)
          point: [0.0, 2.5, 1.5]
          normal: [0.0, 0.9659258262890683, 0.2588190451025207]
          tangent: [1.0, 0.0, 0.0]
          friction: 0.1
        friction_03:                   # the thesis face, mu = 0.3
          point: [0.0, 2.5, 1.5]
          normal: [0.0, 1.0, 0.0]
          tangent: [1.0, 0.0, 0.0]
          friction: 0.3
        friction_06:                   # the thesis face, mu = 0.6
          point: [0.0, 2.5, 1.5]
          normal: [0.0, 1.0, 0.0]
          tangent: [1.0, 0.0, 0.0]
          friction: 0.6
        friction_15:                   # the thesis face, mu = 1.5
          point: [0.0, 2.5, 1.5]
          normal: [0.0, 1.0, 0.0]
          tangent: [1.0, 0.0, 0.0]
          friction: 1.5
    plant:                              # the simulated robot against the controller's model (identical here)
      mass_scale: 1.0
      inertia_scale: 1.0
      com_offset_m: [0.0, 0.0, 0.0]     # m, F_B
      thrust_coefficient_scale: 1.0
      drag_coefficient_scale: 1.0
      esc_time_constant_s: 0.0          # s, 0 = robot.esc.time_constant
    disturbances:                       # external forces on the body at the CoM, F_W (none here)
      kinds: []                         # step | gust | turbulence
      start_s: []                       # s
      duration_s: []                    # s
      forces_N: []                      # N, 3 per disturbance
      turbulence_time_constant_s: 0.5   # s
    contact:
      timestep: 0.001                   # s, MuJoCo step (1 kHz)
      cone: elliptic
      impratio: 1.0
      noslip_iterations: 5
      condim: 3
      torsional_friction: 0.005         # m
      rolling_friction: 1.0e-4          # m
      solref: [0.005, 1.0]              # time constant (s), damping ratio
      solimp: [0.95, 0.99, 0.001, 0.5, 2.0]
      solreffriction: [1.0, 1.0]
