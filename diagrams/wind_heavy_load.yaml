# Paper section IV-C, Fig. 6: about 10 knots (5.14 m/s) of wind along +x and +y of the
# world between 10 s and 20 s, with a load of 20 x the nominal mass (28 kg) in the
# simulated plant; the controller keeps its nominal model. We read "along both x and y"
# as 5.14 m/s on each axis. Starting at rest at the equilibrium.
plant:
  load_mass: 28.0
wind:
  windows:
    - start: 10.0
      end: 20.0
      velocity: [5.14, 5.14, 0.0]
duration: 30.0
