# Schema of the world (values: config/world.yaml).  Format: aphi_base/schema.py.
world:
  wall:
    type: string
    unit: "-"
    description: The wall variant of this run (a key of world.walls).
    validation: {one_of: [low, high]}
  wall_plane_y:
    type: double
    unit: m
    description: The wall face is the plane y_W = wall_plane_y; y_S = +y_W points into it.
  start_position:
    type: double_array
    unit: m
    description: End-effector position at t = 0 in F_W (hover).
    validation: {length: 3}
  start_yaw_deg:
    type: double
    unit: deg
    description: Yaw at t = 0.
    validation: {ge: -180.0, le: 180.0}
  walls:
    low:
      friction:
        type: double
        unit: "1"
        description: Coulomb friction coefficient mu of the tip on the low-friction wall.
        validation: {ge: 0.0, le: 10.0}
    high:
      friction:
        type: double
        unit: "1"
        description: Coulomb friction coefficient mu of the tip on the high-friction wall.
        validation: {ge: 0.0, le: 10.0}
