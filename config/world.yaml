# The world: start pose, the two walls and the contact settings (SPEC section 3).
/**:
  ros__parameters:
    world:
      wall: low                         # which wall variant this run uses (a key of walls)
      wall_plane_y: 2.5                 # m, the wall face is the plane y_W = wall_plane_y
      start_position: [0.0, 0.0, 1.5]   # m, end-effector position at t = 0 (hover)
      start_yaw_deg: 0.0                # deg
      walls:
        low:
          friction: 0.1                 # Coulomb coefficient mu
        high:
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
