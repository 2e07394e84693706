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
