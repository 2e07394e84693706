# Schema of the external forces on the simulated body (values: config/world.yaml, none; a scenario's
# disturbances: block sets them).  Parallel lists, one entry per disturbance; ground truth only.
disturbances:
  kinds:
    type: string_array
    unit: "-"
    description: Each disturbance's kind - step (constant), gust (1 - cos profile, peak forces_N at mid-duration) or turbulence (seeded band-limited noise, per-axis standard deviation forces_N).
    validation: {one_of: [step, gust, turbulence], custom: [disturbance_lengths]}
  start_s:
    type: double_array
    unit: s
    description: Start time of each disturbance.
    validation: {ge: 0.0, le: 600.0}
  duration_s:
    type: double_array
    unit: s
    description: Duration of each disturbance.
    validation: {gt: 0.0, le: 600.0}
  forces_N:
    type: double_array
    unit: N
    description: 3 per disturbance - the force on the body at the CoM in F_W (step - the force; gust - its peak; turbulence - the per-axis standard deviation, >= 0).
    validation: {ge: -20.0, le: 20.0}
  turbulence_time_constant_s:
    type: double
    unit: s
    description: Correlation time of the turbulence (first-order low-pass of white noise; bandwidth 1 / (2 pi tau)).
    validation: {gt: 0.0, le: 10.0}
