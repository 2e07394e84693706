# Schema of the MuJoCo contact settings (values: config/world.yaml).  Format: aphi_base/schema.py.
contact:
  timestep:
    type: double
    unit: s
    description: MuJoCo physics step.
    validation: {gt: 0.0, le: 0.01}
  cone:
    type: string
    unit: "-"
    description: Friction cone (the pyramidal cone chatters).
    validation: {one_of: [elliptic, pyramidal]}
  impratio:
    type: double
    unit: "1"
    description: Ratio of frictional to normal constraint impedance.
    validation: {gt: 0.0}
  noslip_iterations:
    type: integer
    unit: "1"
    description: Noslip solver iterations (remove friction creep).
    validation: {ge: 0, le: 1000}
  condim:
    type: integer
    unit: "1"
    description: Contact dimensionality of the tip-wall pair (3 = normal + tangential friction).
    validation: {one_of: [1, 3, 4, 6]}
  torsional_friction:
    type: double
    unit: m
    description: Torsional friction coefficient of the tip-wall pair.
    validation: {ge: 0.0}
  rolling_friction:
    type: double
    unit: m
    description: Rolling friction coefficient of the tip-wall pair.
    validation: {ge: 0.0}
  solref:
    type: double_array
    unit: s, 1
    description: Normal solver reference (time constant, damping ratio).
    validation: {length: 2}
  solimp:
    type: double_array
    unit: 1, 1, m, 1, 1
    description: Solver impedance (dmin, dmax, width, midpoint, power).
    validation: {length: 5}
  solreffriction:
    type: double_array
    unit: s, 1
    description: Frictional solver reference of the tip-wall pair.
    validation: {length: 2}
