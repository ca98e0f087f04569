# thesis_rig: the 250 Hz experiment with disturbances fitted by calibrate_rig to thesis Fig 3.10a (PID only);
# CRC/ZORC gains at most 0.5 x the nominal model's exact bound.
scenario:
  name: compare_250hz
  profile: thesis_rig
  duration_s: 1.0
  seed: 0
  initial_state: centred
  disturbances:
    masses:
    - plane: A
      mass_kg: 0.000635765780274548
      angle_deg: 30.0
      radius_m: 0.025
    - plane: B
      mass_kg: 0.0005086126242196383
      angle_deg: 200.0
      radius_m: 0.025
    runout:
    - plane: A
      order: 1
      amplitude_m: 5.0e-06
      phase_deg: 40.0
    - plane: B
      order: 1
      amplitude_m: 5.0e-06
      phase_deg: -60.0
    - plane: A
      order: 3
      amplitude_m: 1.9434507822140877e-06
      phase_deg: 10.0
    - plane: B
      order: 3
      amplitude_m: 1.9434507822140877e-06
      phase_deg: 100.0
    - plane: A
      order: 5
      amplitude_m: 9.861162157490867e-07
      phase_deg: 0.0
    - plane: B
      order: 5
      amplitude_m: 9.861162157490867e-07
      phase_deg: 70.0
    - plane: A
      order: 7
      amplitude_m: 9.5812612373318e-07
      phase_deg: -30.0
    - plane: B
      order: 7
      amplitude_m: 9.5812612373318e-07
      phase_deg: 45.0
    speed:
      times_s:
      - 0.0
      speeds_hz:
      - 250.0
  compare:
    enable_after_s: 0.3
    window_s: 0.2
    harmonics:
    - 1
    - 3
    - 5
    - 7
    channel: xb
    methods:
      pid:
        suppression.method: none
      crc:
        suppression.method: crc
        suppression.crc.gain: 0.17010488281249997
        suppression.crc.cutoff_hz: 2250.0
      zorc:
        suppression.method: zorc
        suppression.zorc.gain: 0.3
      notch:
        suppression.method: notch
        suppression.notch.gain: 60.0
