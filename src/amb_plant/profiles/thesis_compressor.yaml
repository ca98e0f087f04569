# Magnetically suspended centrifugal compressor of the thesis (seed 000), Table 2.1 / 2.2, §5.1.
# Values the thesis does not give are ASSUMED, marked so, with the reason.
/**:
  ros__parameters:
    profile_name: thesis_compressor
    description: "NUAA 7.5 kW magnetically suspended centrifugal compressor (thesis Table 2.2), rated 833 Hz"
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
    # ---------------------------------------------------------------- the rotor-angle sensor (amb_common.angle_sensing)
    # ASSUMED: the thesis names no encoder for the compressor (seeds/README: the rotor-angle signal of
    # ~1066 is of an unnamed kind); 1024 counts/rev, a common optical incremental encoder, whose edge rate at the
    # rated 833 Hz (0.85 MHz) a typical encoder interface takes; the speed as the count difference over a 10 ms gate
    # (a drive's usual M-method window: 0.1 Hz resolution)
    angle_sensor:
      kind: encoder
      counts_per_rev: 1024
      speed_window_s: 0.01
