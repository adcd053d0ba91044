# Paper section IV-B, nominal case B: initial angles up to 1.6 rad (92 degrees) of yaw
# and 0.8 rad of swing; otherwise as case A.
initial_state:
  q: [0.4, 0.8, 1.6, -0.4, -0.8]
