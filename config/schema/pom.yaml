# Schema of the pom node's own parameters (values: config/nodes.yaml).
pom:
  init:
    type: string
    unit: "-"
    description: Initialisation from the first motion-capture pose (mocap) or from initial_position / initial_rpy_deg (given).
    validation: {one_of: [mocap, given]}
  initial_position:
    type: double_array
    unit: m
    description: Initial body (CoM) position in F_W for init = given.
    validation: {length: 3}
  initial_rpy_deg:
    type: double_array
    unit: deg
    description: Initial roll, pitch, yaw (ZYX) for init = given.
    validation: {length: 3, ge: -180.0, le: 180.0}
  diagnostics_every:
    type: integer
    unit: "1"
    description: Diagnostics every this many control periods (and at once when the validity changes).
    validation: {ge: 1}
