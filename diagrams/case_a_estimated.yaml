# Case A (paper section IV-B) on estimated state: the controller acts on the
# StateEstimator's estimate from the simulated onboard IMUs (platform: accelerometer,
# gyroscope, magnetometer; load: accelerometer, gyroscope) with their datasheet noise.
initial_state:
  q: [0.1, 0.2, 0.4, -0.1, -0.2]
feedback: estimated
