# Schema of the ft_bridge node's F/T processing (values: config/estimator.yaml, key ft_bridge).
ft_filter:
  sample_rate:
    type: double
    unit: Hz
    description: F/T sample rate the low-pass is designed for.
    validation: {gt: 0.0, le: 100000.0}
  cutoff:
    type: double
    unit: Hz
    description: Butterworth -3 dB frequency of the force and torque low-pass.
    validation: {gt: 0.0, custom: [below_nyquist]}
  order:
    type: integer
    unit: "1"
    description: Butterworth order.
    validation: {ge: 1, le: 8}
  spike_threshold:
    type: double
    unit: N
    description: A force jump from the last good sample larger than this is a spike (rejected, held).
    validation: {gt: 0.0}
  spike_max_samples:
    type: integer
    unit: "1"
    description: A jump lasting longer than this many samples is a real step, accepted.
    validation: {ge: 1, le: 100000}
  saturation_force:
    type: double
    unit: N
    description: Sensor force range per axis of F_E; a raw component at or beyond it is flagged saturated.
    validation: {gt: 0.0}
  saturation_torque:
    type: double
    unit: N m
    description: Sensor torque range per axis of F_E; a raw component at or beyond it is flagged saturated.
    validation: {gt: 0.0}
  tare_samples:
    type: integer
    unit: "1"
    description: Raw samples averaged by a tare (service ft_bridge/tare in the graph's namespace).
    validation: {ge: 1, le: 10000000}
