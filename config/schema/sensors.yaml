# Schema of the simulated sensors (values: config/sensors.yaml).  Format: aphi_base/schema.py.
sensors:
  mocap:
    rate:
      type: double
      unit: Hz
      description: Motion-capture sample rate.
      validation: {gt: 0.0, le: 1000.0}
    position_noise:
      type: double
      unit: m
      description: Motion-capture position noise, standard deviation per axis of F_W.
      validation: {ge: 0.0}
    attitude_noise_deg:
      type: double
      unit: deg
      description: Motion-capture attitude noise, standard deviation per axis of a small rotation.
      validation: {ge: 0.0}
    latency:
      type: double
      unit: s
      description: Delay of each motion-capture sample (0 = none).
      validation: {ge: 0.0, le: 0.5}
  imu:
    rate:
      type: double
      unit: Hz
      description: IMU sample rate.
      validation: {gt: 0.0, le: 1000.0}
    accel_noise:
      type: double
      unit: m/s^2
      description: Specific-force noise, standard deviation per axis of F_B.
      validation: {ge: 0.0}
    gyro_noise:
      type: double
      unit: rad/s
      description: Angular-rate noise, standard deviation per axis of F_B.
      validation: {ge: 0.0}
  ft:
    rate:
      type: double
      unit: Hz
      description: Force/torque sensor sample rate.
      validation: {gt: 0.0, le: 1000.0}
    force_noise:
      type: double
      unit: N
      description: Force noise, standard deviation per axis of F_E.
      validation: {ge: 0.0}
    torque_noise:
      type: double
      unit: N m
      description: Torque noise, standard deviation per axis of F_E.
      validation: {ge: 0.0}
