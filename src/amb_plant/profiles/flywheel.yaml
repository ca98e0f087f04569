# Maglev flywheel of seed 001 (variable-step LMS vibration suppression), Table 1.  The paper's model is
# single-DOF (P(s) = k_i/(m s^2 - k_h), eq 21); everything it does not give is ASSUMED, marked so.
/**:
  ros__parameters:
    profile_name: flywheel
    description: "Maglev flywheel of seed 001 (Table 1); 2000 rpm 8x-runout case"
    mass_kg: 1.69                         # Table 1, rotor mass
    # ASSUMED: no inertias in the paper.  A disc-type flywheel rotor: I_z = 1/2 m r^2 with r = 60 mm,
    # diametral I_r somewhat larger (shaft length), I_z <= 2 I_r as a rigid body requires.
    inertia_radial_kgm2: 0.0050
    inertia_polar_kgm2: 0.0030
    bearing_a_m: 0.060                    # ASSUMED geometry (symmetric rotor)
    bearing_b_m: 0.060
    sensor_a_m: 0.075
    sensor_b_m: 0.075
    correction_plane_a_m: 0.040
    correction_plane_b_m: 0.040
    correction_radius_m: 0.050            # ASSUMED
    position_stiffness_n_per_m: 149198.0  # Table 1, k_x per radial bearing (read as per bearing)
    current_stiffness_n_per_a: 104.6      # Table 1, k_i
    axial_position_stiffness_n_per_m: 1.0e5   # ASSUMED (no axial data)
    axial_current_stiffness_n_per_a: 60.0     # ASSUMED
    control_rate_hz: 10000.0              # ASSUMED (not in the paper)
    amplifier_bandwidth_hz: 318.3         # Table 1: time constant tau = 0.5 ms -> 1/(2 pi tau)
    current_limit_a: 3.0                  # ASSUMED
    # Table 1 gives sensor resolution 8000 V/m; ASSUMED a +-10 V 16-bit ADC -> 8000 * 3276.8 counts/m
    displacement_counts_per_m: 2.62144e7
    current_counts_per_a: 8192.0          # ASSUMED: +-4 A full scale on a 16-bit ADC
    adc_bits: 16
    sensor_gain: 1.0
    backup_clearance_m: 2.0e-4            # ASSUMED
    axial_backup_clearance_m: 2.0e-4      # ASSUMED
    air_gap_m: 4.0e-4                     # ASSUMED: twice the backup clearance (retainer at half the gap)
    axial_air_gap_m: 4.0e-4               # ASSUMED: as radial
    # Backup bearing (retainer): a duplex pair of 15-degree angular-contact ball bearings at each bearing plane, the
    # usual AMB touchdown arrangement (it takes radial and thrust loads), here 7004 (ASSUMED: 20 mm bore, 11 balls
    # of 6.35 mm on a 31 mm pitch circle). Hertz point contact (Harris & Kotzalas, Rolling Bearing Analysis, 5th
    # ed., vol. 1 ch. 6-7, with Hamrock-Brewe's fits for the ellipticity and elliptic integrals; steel, E' = 2.28e11
    # Pa; groove conformity 0.52 at both races): ball load Q = K_n d_n^1.5, K_n = 8.4e9 N/m^1.5 (inner and outer
    # contact in series). Stribeck's most-loaded ball, Q = 5 F_r / (Z cos a), with d_n = d_r cos a gives per bearing
    # F_r = (Z K_n cos^2.5 a / 5) d_r^1.5; the pair carries twice that: N = K d_r^1.5, K = 2 Z K_n cos^2.5 a / 5 =
    # 3.39e10 N/m^1.5 (tangent 1.5 K^(2/3) F^(1/3): 7.3e7 at 0.1 kN, 1.6e8 at 1 kN, 2.3e8 at 3 kN, 3.4e8 at 10 kN
    # [N/m]). The exact zero-clearance load integral (J_r(0.5) = 0.2288 instead of 1/5) would make it 15 % stiffer,
    # the series compliance of journal, rings and housing softer. The thrust face uses the same law and K (ASSUMED).
    # Damping: N = K d^1.5 + eta d^(1/4) d' (Tsuji, Tanaka & Ishida 1992), which gives one restitution at every
    # impact speed; eta follows from the ASSUMED restitution e = 0.77 (amb_plant.simulator.hertz_damping_ratio),
    # that of the linear 2e8 N/m, 2e3 N s/m contact this replaced. Never tensile (amb_plant.kernels).
    backup_hertz_constant_n_per_m1_5: 3.39e10
    backup_restitution: 0.77
    contact_friction: 0.1                 # ASSUMED: steel journal sliding on the inner race (simulator docstring)
    gravity_m_s2: 9.81
    gravity_direction: [0.0, -1.0, 0.0]   # ASSUMED horizontal shaft
    rated_speed_hz: 400.0                 # ASSUMED (the paper runs 2000 rpm = 33.3 Hz)
    sensor_noise_m: 0.0
    coil_resistance_ohm: 1.0              # ASSUMED, loss proxy only
    pid:                                  # ASSUMED: chosen here (the paper gives none): S0 peak 6.2 dB
      kp: 2000.0
      ki: 30000.0
      kd: 8.0
      derivative_filter_hz: 2000.0
    axial_pid:
      kp: 3000.0
      ki: 60000.0
      kd: 5.0
      derivative_filter_hz: 2000.0
    # ---------------------------------------------------------------- the rotor-angle sensor (amb_common.angle_sensing)
    # ASSUMED: seed 001 names no angle sensor; 1024 counts/rev (a common optical incremental encoder); the
    # speed over a 20 ms gate (0.05 Hz resolution at the paper's 33 Hz)
    angle_sensor:
      kind: encoder
      counts_per_rev: 1024
      speed_window_s: 0.02
