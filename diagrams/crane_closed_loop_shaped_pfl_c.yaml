# Crane transport (docs/crane.md): the 5 m move with a ZV shaper designed for the closed loop's
# oscillatory mode (shaping.modes: closed_loop: PFL-C's poles with the crane, about 0.477 Hz,
# damping ratio 0.198; Drake's Linearize) and PFL-C not told the acceleration (feed_forward:
# false): what shaping buys when the controller treats the move as a disturbance.
crane: {feed_forward: false}
trolley_move: {start: [0.0, 0.0], goal: [5.0, 0.0]}
shaping: {kind: zv, modes: closed_loop}
duration: 20.0
