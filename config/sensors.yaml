# Simulated sensors (SPEC section 5 defaults).  All noise is zero-mean Gaussian, standard
# deviation given here, drawn from the simulator's seeded generator.
/**:
  ros__parameters:
    sensors:
      mocap:
        rate: 100.0                     # Hz
        position_noise: 0.0005          # m
        attitude_noise_deg: 0.1         # deg, per axis of a small rotation
        latency: 0.0                    # s, delay of each sample (0 = none)
      imu:
        rate: 1000.0                    # Hz
        accel_noise: 0.05               # m/s^2, specific force
        gyro_noise: 0.005               # rad/s
      ft:
        rate: 1000.0                    # Hz
        force_noise: 0.05               # N
        torque_noise: 0.005             # N m
