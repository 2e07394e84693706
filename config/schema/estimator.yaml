# Schema of the pom node's error-state Kalman filter (values: config/estimator.yaml, key pom).
estimator:
  imu_rate:
    type: double
    unit: Hz
    description: Nominal IMU rate (sizes the history, converts the noise to densities).
    validation: {gt: 0.0, le: 100000.0}
  accel_noise:
    type: double
    unit: m/s^2
    description: Specific-force white noise, standard deviation per sample at imu_rate.
    validation: {gt: 0.0}
  gyro_noise:
    type: double
    unit: rad/s
    description: Angular-rate white noise, standard deviation per sample at imu_rate.
    validation: {gt: 0.0}
  accel_bias_walk:
    type: double
    unit: m/s^2/sqrt(s)
    description: Accelerometer bias random walk.
    validation: {ge: 0.0}
  gyro_bias_walk:
    type: double
    unit: rad/s/sqrt(s)
    description: Gyro bias random walk.
    validation: {ge: 0.0}
  mocap_position_noise:
    type: double
    unit: m
    description: Motion-capture position noise, standard deviation per axis.
    validation: {gt: 0.0}
  mocap_attitude_noise_deg:
    type: double
    unit: deg
    description: Motion-capture attitude noise, standard deviation per axis of a small rotation.
    validation: {gt: 0.0, le: 90.0}
  initial_position_std:
    type: double
    unit: m
    description: Initial position standard deviation per axis.
    validation: {gt: 0.0}
  initial_velocity_std:
    type: double
    unit: m/s
    description: Initial velocity standard deviation per axis.
    validation: {gt: 0.0}
  initial_attitude_std_deg:
    type: double
    unit: deg
    description: Initial attitude standard deviation per axis.
    validation: {gt: 0.0, le: 180.0}
  initial_accel_bias_std:
    type: double
    unit: m/s^2
    description: Initial accelerometer-bias standard deviation per axis.
    validation: {gt: 0.0}
  initial_gyro_bias_std:
    type: double
    unit: rad/s
    description: Initial gyro-bias standard deviation per axis.
    validation: {gt: 0.0}
  history_length:
    type: double
    unit: s
    description: Rewind window for delayed motion capture; older poses are rejected as stale.
    validation: {gt: 0.0, le: 10.0, custom: [history_two_samples]}
  covariance_step:
    type: double
    unit: s
    description: Longest chunk over which the covariance is propagated with one transition matrix.
    validation: {gt: 0.0, custom: [covariance_step_range]}
  gate_chi2:
    type: double
    unit: "1"
    description: Mahalanobis gate on the 6-dof motion-capture innovation (chi-square value).
    validation: {gt: 0.0}
  gate_reset_count:
    type: integer
    unit: "1"
    description: Consecutive gated samples after which the filter re-initialises on motion capture (0 = never).
    validation: {ge: 0, le: 1000000}
  max_mocap_age:
    type: double
    unit: s
    description: The estimate is flagged invalid past this motion-capture age.
    validation: {gt: 0.0}
  max_position_std:
    type: double
    unit: m
    description: The estimate is flagged invalid when a position standard deviation exceeds this.
    validation: {gt: 0.0}
  max_specific_force:
    type: double
    unit: m/s^2
    description: IMU samples with a larger specific-force norm are rejected.
    validation: {gt: 0.0, custom: [above_gravity]}
  max_angular_rate:
    type: double
    unit: rad/s
    description: IMU samples with a larger angular-rate norm are rejected.
    validation: {gt: 0.0}
  gravity:
    type: double
    unit: m/s^2
    description: Gravitational acceleration g along -z_W (keep equal to robot.gravity).
    validation: {gt: 0.0}
