name: paper-table3
links:
  shoulder:
    length: 0.25
    com: 0.073
    inertia: 0.065
    mass: 6.32
  elbow:
    length: 0.25
    com: 0.09
    inertia: 0.056
    mass: 5.51
  wrist:
    length: 0.25
    com: 0.11
    inertia: 0.011
    mass: 1.37
z_axis:
  moving_mass: 25.0
  stroke: 0.35
limits:
  shoulder:
    position:
    - -3.3
    - 3.3
    velocity: 6.0
    acceleration: 30.0
    effort: 60.0
  elbow:
    position:
    - -3.05
    - 3.05
    velocity: 8.0
    acceleration: 40.0
    effort: 40.0
  wrist:
    position:
    - -3.3
    - 3.3
    velocity: 10.0
    acceleration: 60.0
    effort: 10.0
  z:
    position:
    - 0.0
    - 0.35
    velocity: 0.5
    acceleration: 5.0
    effort: 600.0
payload:
  mass: 0.0
  offset: 0.0
  inertia: 0.0
rated_payload: 1.0
gravity: 9.80665
