# Case B (paper section IV-B) on estimated state; see case_a_estimated.yaml.
initial_state:
  q: [0.4, 0.8, 1.6, -0.4, -0.8]
feedback: estimated
