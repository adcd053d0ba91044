# Crane transport (docs/crane.md): crane_shaped_pfl_c (the 5 m move shaped by zv_two_modes for
# the passive modes, PFL-C knowing the shaped acceleration: fed forward and the plumb set point)
# on the platform's thrusters (docs/thrusters.md: four 15-inch rotors, at most 28 N each, motor
# lag 0.095 s).
actuation: thrusters
crane: {feed_forward: true, hold_plumb: true}
trolley_move: {start: [0.0, 0.0], goal: [5.0, 0.0]}
shaping: {kind: zv_two_modes, modes: passive}
duration: 20.0
