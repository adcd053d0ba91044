# Crane transport (docs/crane.md): the 5 m move with the two-mode ZV shaper of crane_shaped
# (zv_two_modes, designed for the passive chain's modes) on the trolley command and PFL-C
# knowing the trolley's (shaped) commanded acceleration: fed forward, and the plumb set point.
crane: {feed_forward: true, hold_plumb: true}
trolley_move: {start: [0.0, 0.0], goal: [5.0, 0.0]}
shaping: {kind: zv_two_modes, modes: passive}
duration: 20.0
