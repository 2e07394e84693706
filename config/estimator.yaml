# State estimation (pom) and F/T bridge (ft_bridge) parameters, keyed by node name.
# Loaded by aphi_control.core.estimator.load_estimator_params and
# aphi_control.core.ft_filter.load_ft_filter_params, and by the nodes with --params-file.
pom:
  ros__parameters:
    estimator:
      imu_rate: 1000.0                  # Hz, nominal IMU rate (sizes the history)
      accel_noise: 0.05                 # m/s^2, specific-force std per sample (SPEC section 5)
      gyro_noise: 0.005                 # rad/s, angular-rate std per sample (SPEC section 5)
      accel_bias_walk: 0.001            # m/s^2/sqrt(s), accelerometer bias random walk
      gyro_bias_walk: 0.0001            # rad/s/sqrt(s), gyro bias random walk
      mocap_position_noise: 0.0005      # m, per axis (SPEC section 5)
      mocap_attitude_noise_deg: 0.1     # deg, per axis (SPEC section 5)
      initial_position_std: 0.2         # m; covers a 10 cm initial error at 0.5 sigma
      initial_velocity_std: 0.5         # m/s
      initial_attitude_std_deg: 15.0    # deg; covers a 10 deg initial error
      initial_accel_bias_std: 0.2       # m/s^2
      initial_gyro_bias_std: 0.02       # rad/s
      history_length: 0.5               # s, rewind window for delayed motion capture
      covariance_step: 0.01             # s, covariance propagated in chunks of <= 10 IMU samples
      gate_chi2: 22.458                 # chi-square(6 dof) 0.999 quantile: 0.1 % false rejections
      gate_reset_count: 50              # consecutive gated samples (0.5 s at 100 Hz) -> re-initialise
      max_mocap_age: 0.2                # s, estimate flagged invalid past this motion-capture age
      max_position_std: 0.002           # m, estimate flagged invalid past this position std
      max_specific_force: 160.0         # m/s^2 (about 16 g), larger IMU samples are rejected
      max_angular_rate: 35.0            # rad/s (about 2000 deg/s), larger IMU samples are rejected
      gravity: 9.81                     # m/s^2, equal to robot.gravity

ft_bridge:
  ros__parameters:
    ft_filter:
      sample_rate: 1000.0               # Hz, F/T sensor rate (SPEC section 5)
      cutoff: 30.0                      # Hz, Butterworth -3 dB frequency
      order: 2                          # Butterworth order
      spike_threshold: 20.0             # N, |f - last good f| between consecutive samples
      spike_max_samples: 5              # a jump lasting longer than this is a real step, accepted
      saturation_force: 150.0           # N, per axis, raw force at or beyond is flagged saturated
      saturation_torque: 10.0           # N m, per axis
      tare_samples: 500                 # samples averaged by a tare (0.5 s at 1 kHz)
