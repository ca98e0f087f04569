# thesis_rig: the thesis compressor AS THE THESIS MEASURED IT (seed 000 §3.3, §5.1, §5.3).
# The nominal part below is thesis_compressor's, unchanged: it is what the controllers, bounds, estimators and
# identifications use.  What makes the simulated plant behave like the hardware is added at the end:
#   imperfections:  physical, each from the thesis or ASSUMED with the reason;
#   modes:          the shaft's first bending mode (ROSS, src/amb_plant/shafts/thesis_rig.yaml);
#   truth_file:     the calibrated plant truth (per-channel sensor gains), fitted by calibrate_rig to the thesis'
#                   PID-only measurements; only the plant opens it (amb_plant.truth).
# Values the thesis does not give are ASSUMED, marked so, with the reason.
/**:
  ros__parameters:
    profile_name: thesis_rig
    description: "NUAA 7.5 kW compressor as measured (thesis §3.3, §5.3): imperfections, bending mode, calibrated truth"
    mass_kg: 3.9                          # Table 2.2
    # ASSUMED: the thesis gives no inertias. Uniform steel shaft (7850 kg/m^3) of 0.30 m length (the
    # correction planes sit at +-0.14 m) with the table's 3.9 kg -> radius 22.96 mm:
    # I_r = m (3 r^2 + L^2) / 12, I_z = m r^2 / 2.
    inertia_radial_kgm2: 0.02976
    inertia_polar_kgm2: 0.001028
    bearing_a_m: 0.08                     # l_bA, Table 2.2
    bearing_b_m: 0.08                     # l_bB
    sensor_a_m: 0.12                      # l_sA
    sensor_b_m: 0.12                      # l_sB
    correction_plane_a_m: 0.14            # l_cA
    correction_plane_b_m: 0.14            # l_cB
    # ASSUMED: just outside the 23 mm shaft radius. The thesis gives no radius (36 holes at 10 deg "near the
    # rim"). Its Fig 4.10/4.11 levels (1.1 A, 30 um) would need ~100 mm for the current but ~70 mm for the
    # displacement: no radius fits both (their ratio is radius-independent), so the gap is elsewhere
    # (PID gain at 250 Hz, amplitude definitions, the rotor's own unbalance ~100 mg per plane).
    correction_radius_m: 0.025
    position_stiffness_n_per_m: 2.38e5    # |k_s| of Table 2.2 (destabilising; thesis writes -2.38e5 in eq 2.4's form)
    current_stiffness_n_per_a: 67.0       # k_i, Table 2.2
    axial_position_stiffness_n_per_m: 1.5e5   # ASSUMED (no axial data in the thesis)
    axial_current_stiffness_n_per_a: 60.0     # ASSUMED
    control_rate_hz: 12500.0              # f_s, Table 2.2
    amplifier_bandwidth_hz: 2000.0        # ASSUMED: thesis G_w(s) read as first order; typical PWM amplifier
    current_limit_a: 6.0                  # rated coil current +-6 A (§5.1)
    displacement_counts_per_m: 6.5534e6   # eq 5.1: 20 V/mm sensor, 16-bit +-10 V ADC
    current_counts_per_a: 8329.4          # eq 5.2: 31 mOhm shunt x 8.2 x 10, 16-bit +-10 V ADC
    adc_bits: 16
    sensor_gain: 1.0                      # k_se folded into displacement_counts_per_m
    backup_clearance_m: 2.5e-4            # ASSUMED: half of a 0.5 mm air gap
    axial_backup_clearance_m: 2.5e-4      # ASSUMED
    air_gap_m: 5.0e-4                     # ASSUMED: the 0.5 mm air gap the clearance is half of
    axial_air_gap_m: 5.0e-4               # ASSUMED: as radial
    # Backup bearing (retainer): a duplex pair of 15-degree angular-contact ball bearings at each bearing plane, the
    # usual AMB touchdown arrangement (it takes radial and thrust loads), here 7009 (45 mm bore for the 46 mm shaft;
    # ASSUMED 16 balls of 7.94 mm on a 60 mm pitch circle). Hertz point contact (Harris & Kotzalas, Rolling Bearing
    # Analysis, 5th ed., vol. 1 ch. 6-7, with Hamrock-Brewe's fits for the ellipticity and elliptic integrals;
    # steel, E' = 2.28e11 Pa; groove conformity 0.52 at both races): ball load Q = K_n d_n^1.5, K_n = 9.4e9 N/m^1.5
    # (inner and outer contact in series). Stribeck's most-loaded ball, Q = 5 F_r / (Z cos a), with d_n = d_r cos a
    # gives per bearing F_r = (Z K_n cos^2.5 a / 5) d_r^1.5; the pair carries twice that: N = K d_r^1.5, K = 2 Z K_n
    # cos^2.5 a / 5 = 5.52e10 N/m^1.5 (tangent 1.5 K^(2/3) F^(1/3): 1e8 at 0.1 kN, 2.2e8 at 1 kN, 3.1e8 at 3 kN,
    # 4.7e8 at 10 kN [N/m]). The exact zero-clearance load integral (J_r(0.5) = 0.2288 instead of 1/5) would make it
    # 15 % stiffer, the series compliance of journal, rings and housing softer. The thrust face uses the same law
    # and K (ASSUMED). Damping: N = K d^1.5 + eta d^(1/4) d' (Tsuji, Tanaka & Ishida 1992), which gives one
    # restitution at every impact speed; eta follows from the ASSUMED restitution e = 0.88
    # (amb_plant.simulator.hertz_damping_ratio), that of the linear 3e8 N/m, 2e3 N s/m contact this replaced. Never
    # tensile (amb_plant.kernels).
    backup_hertz_constant_n_per_m1_5: 5.52e10
    backup_restitution: 0.88
    contact_friction: 0.1                 # ASSUMED: steel journal sliding on the inner race (simulator docstring)
    gravity_m_s2: 9.81
    gravity_direction: [0.0, -1.0, 0.0]   # horizontal shaft, y up
    rated_speed_hz: 833.0                 # Table 2.1
    sensor_noise_m: 0.0
    coil_resistance_ohm: 1.0              # ASSUMED, for the AC loss proxy only
    pid:                                  # radial channels xa, xb, ya, yb
      kp: 10000.0                         # [A/m]
      ki: 300000.0                        # [A/(m s)]
      kd: 14.0                            # [A s/m]
      derivative_filter_hz: 2500.0
    axial_pid:
      kp: 7500.0
      ki: 200000.0
      kd: 18.0
      derivative_filter_hz: 2500.0
    # ---------------------------------------------------------------- the rig's imperfections (amb_plant.imperfections)
    imperfections:
      sensor:
        # ASSUMED 0.3 um rms white per channel: eddy-current probe of 20 V/mm (§5.1) -> 6 mV rms at the ADC, the
        # order of PWM pick-up in a switching-amplifier AMB cabinet; the 16-bit ADC step is 0.15 um (eq 5.1).
        noise_rms_m: [3.0e-7, 3.0e-7, 3.0e-7, 3.0e-7, 3.0e-7]
        # ASSUMED 0.1 um rms of 1/f drift between 1 Hz and 2 kHz (probe temperature, target material).
        pink_noise_rms_m: [1.0e-7, 1.0e-7, 1.0e-7, 1.0e-7, 1.0e-7]
        pink_band_hz: [1.0, 2000.0]
        # ASSUMED: a 2nd-order anti-alias filter at 5 kHz in the signal conditioning before the 12.5 kHz ADC
        # (the thesis names "signal conditioning circuits", §5.1, without values).
        lowpass_order: 2
        lowpass_corner_hz: 5000.0
      amplifier:
        # Full-bridge switching amplifier on a 50 V bus (§5.1: "母线电压选取为 50V"), hysteresis current control.
        supply_voltage_v: 50.0
        # Derived: the magnet pair of k_i = 67 N/A at g0 = 0.5 mm has i0 = g0 k_x/k_i = 1.78 A and force constant
        # k = k_i g0^2/(4 i0) = 2.36e-6 N m^2/A^2 = mu0 N^2 A/4; a C-core magnet (two air gaps) has
        # L = mu0 N^2 A/(2 g0) = 2k/g0 = 9.4 mH.  Slew limit (V - R i)/L = 5.3 kA/s at zero current.
        inductance_h: 9.4e-3
        # ASSUMED: 0.1 ms lag of the force behind the coil current (eddy currents in a laminated stator).
        eddy_time_constant_s: 1.0e-4
        # Controller computation + PWM-update latency: left 0 here, to be fitted by the calibration (issue 23).
        command_delay_s: 0.0
        # The moving rotor's motional EMF k_i x_b' in the coils (physics, nothing to choose: k_i is the plant's true
        # current stiffness); about 2 V at 20 um and 250 Hz with k_i = 67 N/A (amb_plant.imperfections).
        back_emf: true
        # ASSUMED 0.15 A band: the thesis names hysteresis control of the full bridges (§5.1) but not its band. With
        # the 50 V bus and 9.4 mH it switches at f_sw = V_s/(2 h L) = 17.7 kHz unloaded, the 10-20 kHz usual for
        # such bridges, with 0.15 A peak-to-peak of ripple (4 % of the current ADC's 3.9 A range).
        hysteresis_band_a: 0.15
      current_sensor:
        # §5.1, eq 5.2: 31 mOhm shunt, isolation amplifier x 8.2, op-amp x 10, 16-bit ADC on +-10 V: 8329.4 counts/A,
        # 0.12 mA per count (checked against current_counts_per_a above).
        shunt_ohm: 0.031
        gain: [8.2, 10.0]
        adc_range_v: 10.0
        # ASSUMED 2.4 mA rms: the same 6 mV rms of PWM pick-up at the ADC input as the displacement channel's
        # assumption above, over the chain's 2.54 V/A (31 mOhm x 82); the thesis gives no current noise.
        noise_rms_a: [2.4e-3, 2.4e-3, 2.4e-3, 2.4e-3, 2.4e-3]
        # ASSUMED none: the thesis names no filter in the current path.
        lowpass_corner_hz: 0.0
      bearing_force:
        nonlinear: true                     # F = k[(i0+i)^2/(g0-x)^2 - (i0-i)^2/(g0+x)^2] over air_gap_m
        axial_nonlinear: true
      speed:
        # ASSUMED: the motor drive's speed loop leaves 0.05 % ripple at 50 Hz (mains) and 0.02 % rms wander
        # correlated over 50 ms; the thesis gives no drive data.
        ripple_fraction: 5.0e-4
        ripple_hz: 50.0
        jitter_fraction_rms: 2.0e-4
        jitter_correlation_s: 0.05
        # ASSUMED: the drive's steady speed error against the set speed the controller's delay line is built
        # for (thesis ~475: N = w_s/w_d from the set speed).  The thesis gives no drive data; a general-purpose
        # inverter states an output-frequency accuracy of +-0.01 % for a digital set speed (e.g. the Yaskawa
        # A1000 / Mitsubishi FR-A800 catalogue specifications: "digital setting: within +-0.01 %"), taken
        # here as delta = 1e-4.  Declared, not fitted (compare_suppression's ZORC levels against delta are in
        # the lead's notes; the value was not chosen from them).
        steady_error_fraction: 1.0e-4
    # First free-free bending mode of the assumed uniform shaft (python -m amb_plant.modal
    # src/amb_plant/shafts/thesis_rig.yaml thesis_compressor); damping ASSUMED 0.5 % (steel, shrink fits).
    # The bearings sit near its nodes (0.032) and the sensors well outside them (-0.53): non-collocated.
    modes:
      frequencies_hz: [2191.78]
      damping_ratios: [0.005]
      bearing_a: [0.0322912]
      bearing_b: [0.0322912]
      sensor_a: [-0.52885]
      sensor_b: [-0.52885]
      correction_a: [-0.82488]
      correction_b: [-0.82488]
    truth_file: truth/thesis_rig.yaml       # calibrate_rig's fit (plant only)
    # ---------------------------------------------------------------- the rotor-angle sensor (amb_common.angle_sensing)
    # ASSUMED: for balancing the rig records a "rotor-angle signal" (thesis ~1066) of a kind the text does not
    # name; a once-per-revolution keyphasor is the least a balancing rig needs and what such a signal usually is.
    # Its mark at 0 deg (the angle origin of the correction holes), no jitter (no data), the period over one
    # revolution; it is interpolated from 5 Hz (below the 10 Hz where the thesis' run-up of Fig 4.10 starts).
    angle_sensor:
      kind: keyphasor
      pulse_angle_deg: 0.0
      average_revolutions: 1
      min_speed_hz: 5.0
    # The thesis' own timing of CRC and ZORC (thesis ~475: N = w_s/w_d, from the sampling rate and the set
    # speed): the delay line is fixed at N = f_s/f_set samples, not indexed by a measured angle; f_set is the
    # run's set speed (set_speed_hz 0: the one design speed of the run, amb_controller.plugins).
    suppression:
      timing: set_speed
      set_speed_hz: 0.0
