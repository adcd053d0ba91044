# Crane transport (docs/crane.md): the 5 m move with PFL-C knowing the trolley's commanded
# acceleration: fed forward into the law (the base-acceleration term), and the set point moved
# to the equilibrium that holds the load plumb below the trolley (hold_plumb, the acceleration
# averaged over plumb_blend_time, 0.25 s; docs/crane.md section 7).
crane: {feed_forward: true, hold_plumb: true}
trolley_move: {start: [0.0, 0.0], goal: [5.0, 0.0]}
duration: 20.0
