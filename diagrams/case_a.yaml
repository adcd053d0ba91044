# Paper section IV-B, nominal case A: stabilization of the 5-DOF system about its
# equilibrium q = 0 from a small initial perturbation, nominal plant, simulation gains,
# gravity and Coriolis compensation on, controller at 1 kHz (all scenario defaults).
initial_state:
  q: [0.1, 0.2, 0.4, -0.1, -0.2]
