# Schema of the world (values: config/world.yaml).  Format: aphi_base/schema.py.
world:
  wall:
    type: string
    unit: "-"
    description: The surface this run pushes on (a key of world.surfaces).
    validation: {not_empty: true, custom: [wall_is_surface]}
  start_position:
    type: double_array
    unit: m
    description: End-effector position at t = 0 in F_W (hover) of a world-frame task (a surface-frame task starts at its first waypoint).
    validation: {length: 3}
  start_yaw_deg:
    type: double
    unit: deg
    description: Yaw at t = 0 of a world-frame task.
    validation: {ge: -180.0, le: 180.0}
  default_extent:
    type: double_array
    unit: m
    description: Face size along x_S and z_S of a surface that gives no extent of its own.
    validation: {length: 2, gt: 0.0}
  surfaces:
    "*":
      point:
        type: double_array
        unit: m
        description: A point on the planar surface in F_W (the origin of surface-frame tasks).
        validation: {length: 3}
      normal:
        type: double_array
        unit: "1"
        description: Unit normal in F_W from free space into the surface (y_S, the push direction); at most 20 deg from horizontal.
        validation: {length: 3, custom: [surface_frame]}
      tangent:
        type: double_array
        unit: "1"
        description: A direction in F_W fixing x_S (its part orthogonal to the normal, normalised); not parallel to the normal.
        validation: {length: 3}
      friction:
        type: double
        unit: "1"
        description: Coulomb friction coefficient mu of the tip on this surface.
        validation: {ge: 0.0, le: 10.0}
      extent:
        type: double_array
        unit: m
        description: Size of the face along x_S and z_S, centred on the point along x_S, standing on the floor (default world.default_extent).
        validation: {length: 2, gt: 0.0}
        optional: true
      contact:
        torsional_friction:
          type: double
          unit: m
          description: Torsional friction of the tip on this surface (default contact.torsional_friction).
          validation: {ge: 0.0}
          optional: true
        rolling_friction:
          type: double
          unit: m
          description: Rolling friction of the tip on this surface (default contact.rolling_friction).
          validation: {ge: 0.0}
          optional: true
        solref:
          type: double_array
          unit: s, 1
          description: Normal solver reference of the tip on this surface (default contact.solref).
          validation: {length: 2}
          optional: true
        solimp:
          type: double_array
          unit: 1, 1, m, 1, 1
          description: Solver impedance of the tip on this surface (default contact.solimp).
          validation: {length: 5}
          optional: true
        solreffriction:
          type: double_array
          unit: s, 1
          description: Frictional solver reference of the tip on this surface (default contact.solreffriction).
          validation: {length: 2}
          optional: true
