# Crane transport (docs/crane.md): the 5 m move with PFL-C on the fixed set point q = 0, the
# trolley's acceleration not known to the controller (feed_forward: false): it sees the move
# only through the chain's state, as an unknown disturbance.
crane: {feed_forward: false}
trolley_move: {start: [0.0, 0.0], goal: [5.0, 0.0]}
duration: 20.0
