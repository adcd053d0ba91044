# Paper section IV-C, Fig. 7 and Table II ("uncertain"): the simulated plant has Table I's
# uncertain parameters while the controller and the estimator keep the nominal model, and
# the accelerometers carry the paper's noise (variance 1 (m/s^2)^2, read as in
# drake_pfl/sensors.py). The controller acts on the estimate from the onboard IMUs.
# Initial state: case A.
plant:
  platform_mass: 10.06
  load_mass: 20.4
  platform_inertia: [0.75, 0.75, 0.5]
initial_state:
  q: [0.1, 0.2, 0.4, -0.1, -0.2]
feedback: estimated
sensors:
  noise: paper
# The filter is not told about the mismatch; its process noise is raised to cover it
# (with the nominal defaults its yaw estimate drifts by ~0.15 rad).
estimator:
  process_std_q: 1.0e-4
  process_std_v: 3.0e-2
