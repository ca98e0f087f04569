# Every imperfection and a plant truth at once (amb_plant.imperfections, amb_plant.truth, amb_plant.modal):
# the determinism test runs it in-process and in the graph and wants bit-identical traces.  Values are
# illustrative (of the thesis_rig's order), not a calibration.
scenario:
  name: all_imperfections
  profile: thesis_compressor
  duration_s: 0.6
  seed: 11
  initial_state: resting
  disturbances:
    masses:
      - {plane: A, mass_kg: 300.0e-6, angle_deg: 30.0}
      - {plane: B, mass_kg: 250.0e-6, angle_deg: 200.0}
    runout:
      - {plane: A, order: 1, amplitude_m: 2.0e-6, phase_deg: 40.0}
      - {plane: B, order: 3, amplitude_m: 1.0e-6, phase_deg: 100.0}
    speed: {times_s: [0.0, 0.25, 0.45], speeds_hz: [0.0, 0.0, 250.0]}
  plant:
    truth:                                  # the plant, not the controller's profile
      position_stiffness_n_per_m: ["+10%", "+5%"]
      current_stiffness_n_per_a: ["-10%", "-8%"]
      sensor_gain: [1.02, 0.98, 1.0, 1.01, 1.0]
      sensor_offset_m: [1.0e-6, 0.0, -1.0e-6, 0.0, 0.0]
      amplifier_bandwidth_hz: "-20%"
      mass_kg: "+2%"
    imperfections:
      sensor: {noise_rms_m: [3.0e-7, 3.0e-7, 3.0e-7, 3.0e-7, 3.0e-7], pink_noise_rms_m: [2.0e-7, 2.0e-7, 2.0e-7, 2.0e-7, 2.0e-7],
               pink_band_hz: [5.0, 2000.0], lowpass_order: 2, lowpass_corner_hz: 4000.0}
      amplifier: {inductance_h: 5.0e-3, supply_voltage_v: 60.0, eddy_time_constant_s: 5.0e-5,
                  command_delay_s: [1.0e-4, 1.3e-4, 1.0e-4, 1.3e-4, 8.0e-5], back_emf: true,
                  hysteresis_band_a: 0.15}
      current_sensor: {shunt_ohm: 0.031, gain: [8.2, 10.0], adc_range_v: 10.0,
                       noise_rms_a: [2.4e-3, 2.4e-3, 2.4e-3, 2.4e-3, 2.4e-3], lowpass_corner_hz: 3000.0}
      bearing_force: {nonlinear: true, axial_nonlinear: true}
      speed: {ripple_fraction: 0.002, ripple_hz: 17.0, jitter_fraction_rms: 0.001, jitter_correlation_s: 0.05}
      forces: {frequencies_hz: [123.0], amplitudes_n: [1.0], phases_deg: [0.0], channels: [ya], broadband_rms_n: 0.2}
    modes:                                  # the thesis shaft's first bending mode (python -m amb_plant.modal)
      frequencies_hz: [2191.78]
      damping_ratios: [0.005]
      bearing_a: [0.0322912]
      bearing_b: [0.0322912]
      sensor_a: [-0.52885]
      sensor_b: [-0.52885]
      correction_a: [-0.82488]
      correction_b: [-0.82488]
