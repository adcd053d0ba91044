# Crane transport (docs/crane.md): crane_pfl_c_feed_forward (the 5 m move, PFL-C knowing the
# trolley's commanded acceleration: fed forward, and the plumb set point) on the platform's
# thrusters (docs/thrusters.md: four 15-inch rotors, at most 28 N each, motor lag 0.095 s)
# instead of the ideal wrench.
actuation: thrusters
crane: {feed_forward: true, hold_plumb: true}
trolley_move: {start: [0.0, 0.0], goal: [5.0, 0.0]}
duration: 20.0
