# The molecular pump (seed 002) with the imperfections of a real rig, for `speed_ramp --in-process --truth`
# (the --truth format of amb_plant.truth: only the plant reads it).  Values ASSUMED where seed 002 is silent.
imperfections:
  sensor:
    # the profile's 92 nm white noise stays; ASSUMED 50 nm of 1/f drift (probe temperature during the run-up)
    pink_noise_rms_m: [5.0e-8, 5.0e-8, 5.0e-8, 5.0e-8, 5.0e-8]
    pink_band_hz: [0.5, 2000.0]
    # ASSUMED: 2nd-order anti-alias filter at 4 kHz before the (ASSUMED) 10 kHz ADC
    lowpass_order: 2
    lowpass_corner_hz: 4000.0
  # No eddy-current lag of the force behind the current (it was 0.1 ms, ASSUMED "as thesis_rig"): seed 002 models the
  # whole actuator lag as its amplifier g_a = A_a/(T_a s + 1), T_a = 1.12 ms (eq 18; §4.2 "the power amplifier's
  # phase lag" is what excites the nutation), which the profile's amplifier_bandwidth_hz realises, and designs
  # Table 1 on it for a 20 deg nutation margin.  Seed 002's rig runs to 350 Hz on that design, so its lag beyond
  # g_a at the 350 Hz nutation crossover (250.3 Hz, margin 21.5 deg on eq 19) is below 21.5 deg.  The ASSUMED
  # 10 kHz loop's 1.5 samples (computation + ZOH) take 13.5 deg of it and the anti-alias filter above 5.1 deg:
  # 2.9 deg (32 us) are left, less than a 0.1 ms eddy lag's 8.9 deg (with which the pump went unstable above
  # ~305 Hz and touched down at 332-334 Hz: amb_controller.cross_feedback.lag_budget, test_pump_validation).  This
  # bound is taken from the rig's data, so the run-up's "no touchdown" is a FITTED row of
  # config/molecular_pump_measurements.yaml, not a prediction.
  bearing_force:
    nonlinear: true                       # over the profile's s_0 = 0.1 mm (Table 2)
  speed:
    # ASSUMED: the pump motor's drive ripple 0.05 % at 50 Hz and 0.02 % rms wander (50 ms), as thesis_rig
    ripple_fraction: 5.0e-4
    ripple_hz: 50.0
    jitter_fraction_rms: 2.0e-4
    jitter_correlation_s: 0.05
