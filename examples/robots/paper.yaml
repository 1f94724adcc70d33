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
    effort: 24.0
  wrist:
    position:
    - -3.3
    - 3.3
    velocity: 10.0
    acceleration: 60.0
    effort: 4.5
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
drives:
  shoulder:
    motor:
      torque_constant: 3.0
      back_emf: 3.0
      resistance: 1.2
      inductance: 0.0024
      rotor_inertia: 0.004
      peak_current: 20.0
      continuous_current: 8.0
      bus_voltage: 320.0
    encoder:
      counts: 4000000.0
    friction:
      viscous: 0.05
      coulomb: 0.3
      stribeck: 0.1
      stribeck_velocity: 0.01
      smoothing_velocity: 0.001
      model: lugre
      bristle_stiffness: 20000.0
      bristle_damping: 16.240765252906034
  elbow:
    motor:
      torque_constant: 0.8
      back_emf: 0.8
      resistance: 0.8
      inductance: 0.0016
      rotor_inertia: 0.002
      peak_current: 30.0
      continuous_current: 12.0
      bus_voltage: 320.0
    encoder:
      counts: 4000000.0
    friction:
      viscous: 0.04
      coulomb: 0.2
      stribeck: 0.05
      stribeck_velocity: 0.01
      smoothing_velocity: 0.001
      model: lugre
      bristle_stiffness: 12499.999999999998
      bristle_damping: 6.0372075498528295
  wrist:
    motor:
      torque_constant: 0.15
      back_emf: 0.15
      resistance: 0.8
      inductance: 0.0016
      rotor_inertia: 0.0004
      peak_current: 30.0
      continuous_current: 12.0
      bus_voltage: 320.0
    encoder:
      counts: 4000000.0
    friction:
      viscous: 0.01
      coulomb: 0.05
      stribeck: 0.02
      stribeck_velocity: 0.01
      smoothing_velocity: 0.001
      model: lugre
      bristle_stiffness: 3500.0
      bristle_damping: 0.9895428237322526
  z:
    motor:
      torque_constant: 100.0
      back_emf: 100.0
      resistance: 3.0
      inductance: 0.006
      rotor_inertia: 0.0
      peak_current: 6.0
      continuous_current: 3.0
      bus_voltage: 320.0
    encoder:
      counts: 10000000.0
    friction:
      viscous: 5.0
      coulomb: 10.0
      stribeck: 5.0
      stribeck_velocity: 0.01
      smoothing_velocity: 0.001
      model: lugre
      bristle_stiffness: 2999999.9999999995
      bristle_damping: 866.0254037844387
