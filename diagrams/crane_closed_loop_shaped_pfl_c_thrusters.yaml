# Crane transport (docs/crane.md): crane_closed_loop_shaped_pfl_c (the 5 m move, ZV shaped for
# the closed loop's oscillatory mode, PFL-C not told the acceleration) on the platform's
# thrusters (docs/thrusters.md: four 15-inch rotors, at most 28 N each, motor lag 0.095 s): the
# shaper is designed from this loop's own poles, motors included.
actuation: thrusters
crane: {feed_forward: false}
trolley_move: {start: [0.0, 0.0], goal: [5.0, 0.0]}
shaping: {kind: zv, modes: closed_loop}
duration: 20.0
