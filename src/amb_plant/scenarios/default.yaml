# Default scenario (`make run`): the thesis compressor lifts off its backup bearings, then spins up
# to 250 Hz (the thesis' §3.3 test speed) with unbalance on both correction planes and sensor runout.
scenario:
  name: default
  profile: thesis_compressor
  duration_s: 2.0
  seed: 1
  initial_state: resting
  disturbances:
    masses:
      - {plane: A, mass_kg: 300.0e-6, angle_deg: 30.0}
      - {plane: B, mass_kg: 250.0e-6, angle_deg: 200.0}
    runout:
      - {plane: A, order: 1, amplitude_m: 2.0e-6, phase_deg: 40.0}
      - {plane: B, order: 1, amplitude_m: 2.0e-6, phase_deg: -60.0}
      - {plane: A, order: 3, amplitude_m: 1.0e-6, phase_deg: 10.0}
      - {plane: B, order: 3, amplitude_m: 1.0e-6, phase_deg: 100.0}
      - {plane: A, order: 5, amplitude_m: 0.5e-6, phase_deg: 0.0}
      - {plane: B, order: 7, amplitude_m: 0.5e-6, phase_deg: 45.0}
    speed:
      times_s: [0.0, 0.3, 1.3]
      speeds_hz: [0.0, 0.0, 250.0]
  report:
    settle_tolerance_m: 5.0e-6
    settle_within_s: 0.2
