# Paper Fig. 2 (right): holding a non-equilibrium set point, cable 1 swung out and the
# load hanging (nearly) plumb beneath the platform. Starts at rest at q = 0.
reference:
  q: [-0.1, -0.5, 0.0, 0.1, 0.5]
