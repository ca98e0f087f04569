# Axial magnetic bearing of seed 003 (Wang/Cui/Liu 1997, root-locus lead design), Table 1:
# m = 4.5 kg, k_x = 4.21e6 N/m, k_i = 1579 N/A; specs sigma_p <= 5 %, t_s <= 2 ms (5 % band).
# The controlled DOF of this rig is the AXIAL one (channel z).  Seed 003 gives nothing radial: every
# radial value below is an ASSUMED PLACEHOLDER (the thesis compressor's radial bearing data, re-used so
# the profile validates and the radial loops of the simulator are stable) - not data of the seed-003 rig.
/**:
  ros__parameters:
    profile_name: axial_bearing
    description: "Seed 003 axial AMB (m 4.5 kg, k_x 4.21e6 N/m, k_i 1579 N/A); radial values are placeholders"
    mass_kg: 4.5                              # Table 1 (seed 003)
    # ASSUMED placeholders: uniform steel shaft of 0.30 m, radius 26.1 mm for 4.5 kg
    inertia_radial_kgm2: 0.03452
    inertia_polar_kgm2: 0.001533
    bearing_a_m: 0.08                         # ASSUMED placeholder (thesis compressor geometry)
    bearing_b_m: 0.08                         # ASSUMED placeholder
    sensor_a_m: 0.12                          # ASSUMED placeholder
    sensor_b_m: 0.12                          # ASSUMED placeholder
    correction_plane_a_m: 0.14                # ASSUMED placeholder
    correction_plane_b_m: 0.14                # ASSUMED placeholder
    correction_radius_m: 0.028                # ASSUMED placeholder
    position_stiffness_n_per_m: 2.38e5        # ASSUMED placeholder (radial; thesis Table 2.2)
    current_stiffness_n_per_a: 67.0           # ASSUMED placeholder (radial; thesis Table 2.2)
    axial_position_stiffness_n_per_m: 4.21e6  # k_x, Table 1 (seed 003)
    axial_current_stiffness_n_per_a: 1579.0   # k_i, Table 1 (seed 003)
    control_rate_hz: 20000.0                  # ASSUMED: seed 003 designs in continuous time; a fast digital loop
    amplifier_bandwidth_hz: 5000.0            # ASSUMED: seed 003 assumes an ideal current amplifier
    current_limit_a: 6.0                      # ASSUMED
    displacement_counts_per_m: 6.5534e6       # ASSUMED (thesis sensor chain)
    current_counts_per_a: 8329.4              # ASSUMED (thesis shunt chain)
    adc_bits: 16
    sensor_gain: 1.0
    backup_clearance_m: 2.5e-4                # ASSUMED placeholder
    axial_backup_clearance_m: 2.5e-4          # ASSUMED
    air_gap_m: 5.0e-4                     # ASSUMED placeholder: twice the backup clearance
    axial_air_gap_m: 5.0e-4               # ASSUMED: twice the axial backup clearance
    # Backup bearing (retainer): a duplex pair of 15-degree angular-contact ball bearings at each bearing plane, the
    # usual AMB touchdown arrangement (it takes radial and thrust loads), here 7009 (placeholder, as the thesis
    # compressor: 45 mm bore, 16 balls of 7.94 mm on a 60 mm pitch circle). Hertz point contact (Harris & Kotzalas,
    # Rolling Bearing Analysis, 5th ed., vol. 1 ch. 6-7, with Hamrock-Brewe's fits for the ellipticity and elliptic
    # integrals; steel, E' = 2.28e11 Pa; groove conformity 0.52 at both races): ball load Q = K_n d_n^1.5, K_n =
    # 9.4e9 N/m^1.5 (inner and outer contact in series). Stribeck's most-loaded ball, Q = 5 F_r / (Z cos a), with
    # d_n = d_r cos a gives per bearing F_r = (Z K_n cos^2.5 a / 5) d_r^1.5; the pair carries twice that: N = K
    # d_r^1.5, K = 2 Z K_n cos^2.5 a / 5 = 5.52e10 N/m^1.5 (tangent 1.5 K^(2/3) F^(1/3): 1e8 at 0.1 kN, 2.2e8 at 1
    # kN, 3.1e8 at 3 kN, 4.7e8 at 10 kN [N/m]). The exact zero-clearance load integral (J_r(0.5) = 0.2288 instead of
    # 1/5) would make it 15 % stiffer, the series compliance of journal, rings and housing softer. The thrust face
    # uses the same law and K (ASSUMED). Damping: N = K d^1.5 + eta d^(1/4) d' (Tsuji, Tanaka & Ishida 1992), which
    # gives one restitution at every impact speed; eta follows from the ASSUMED restitution e = 0.89
    # (amb_plant.simulator.hertz_damping_ratio), that of the linear 3e8 N/m, 2e3 N s/m contact this replaced. Never
    # tensile (amb_plant.kernels).
    backup_hertz_constant_n_per_m1_5: 5.52e10
    backup_restitution: 0.89
    contact_friction: 0.1                 # ASSUMED: steel journal sliding on the inner race (simulator docstring)
    gravity_m_s2: 9.81
    gravity_direction: [0.0, -1.0, 0.0]       # ASSUMED horizontal shaft (gravity radial, none axial)
    rated_speed_hz: 500.0                     # ASSUMED placeholder (seed 003 gives no speed)
    sensor_noise_m: 0.0
    coil_resistance_ohm: 1.0                  # ASSUMED
    pid:                                      # radial: ASSUMED placeholder gains (thesis compressor's)
      kp: 10000.0
      ki: 300000.0
      kd: 14.0
      derivative_filter_hz: 2500.0
    axial_pid:
      # Seed 003 bisector lead G_c(s) = A_c (1 + s/z)/(1 + s/p) (amb_controller.root_locus.design, sigma_p 5 %,
      # t_s 2 ms): A_c = 6888 A/m, z = 1081 rad/s, p = 4370 rad/s.  As this toolkit's PID (filtered
      # derivative, corner p): kp = A_c, kd = A_c (1/z - 1/p), derivative_filter_hz = p / 2 pi, ki = 0.
      # The lead has no integral action (finite static error constant e_p = A_c k_i / k_x = 2.58, as in
      # seed 003); the eq 14 lag network (T_l = 10 s, alpha = 3) is not a PID term and is left out.
      kp: 6887.96
      ki: 0.0
      kd: 4.7955
      derivative_filter_hz: 695.56
    # ---------------------------------------------------------------- the rotor-angle sensor (amb_common.angle_sensing)
    # ASSUMED: seed 003 gives no speed or angle sensor; 1024 counts/rev (a common optical incremental
    # encoder); the speed over a 10 ms gate
    angle_sensor:
      kind: encoder
      counts_per_rev: 1024
      speed_window_s: 0.01
