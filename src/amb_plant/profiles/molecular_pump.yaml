# Magnetically levitated molecular (turbo) pump of seed 002 (Fu, Xu, Li 2024), Table 2 / Table 1.
# Values the paper does not give are ASSUMED, marked so, with the reason.
#
# EQUIVALENT SYMMETRIC GEOMETRY.  The rig (Table 2) has very unequal bearings placed so that the two
# bearings' moments match (eq 7): bearing A (near the centre of mass) l_ma = 14.33 mm, k_sa = 8.224e5 N/m,
# k_ia = 163 N/A; bearing B l_mb = 105.93 mm, k_sb = 1.112e5 N/m, k_ib = 37 N/A, current-stiffness scale
# s_i = 0.595 (bearing B's controller gain is s_i times A's).  The toolkit's RotorModel has ONE k_x and ONE
# k_i for all radial bearings, so the rig is mapped onto a symmetric rotor that reproduces the rotation
# dynamics of eq 9-10 EXACTLY and the translation dynamics approximately:
#   rotation, negative stiffness   k_h·l_m = l_ma k_sa (l_ma + l_mb)          = 1417.2 N·m/rad
#            = 2·k_x·l_b²
#   rotation, control moment gain  k_i·l_s = l_ma k_ia (l_sb − l_sa)          = 0.26163 N·m·m/A
#            = 2·k_i·l_b·l_s'   (decentralised PID on both planes, collocated l_s' = l_b)
#   translation, current gain      k_ia + s_i·k_ib                            = 185.0 N/A  = 2·k_i
# => k_i = 92.51 N/A, l_b = l_s' = sqrt(0.26163/185.0) = 37.61 mm, k_x = 1417.2/(2 l_b²) = 5.010e5 N/m
#    (translation: 2 k_x = 1.002e6 N/m vs the rig's k_sa + k_sb = 9.336e5 N/m, 7 % more; no coupling of
#     translation and rotation, as the rig's k_sa l_ma = k_sb l_mb gives).
# The paper's rotation loop gain uses l_s = l_sb − l_sa = 0.11196 m (eq 8); with that reading the
# complex-coefficient model reproduces the paper's f_p1 = 1.99 Hz / 174° and f_n1 = 249 Hz at 350 Hz
# (cross_feedback.analyse_speed); the reading l_s = l_sa + l_sb would put the precession crossover at 3 Hz.
# The raw Table 2 values are kept under seed002.* for the complex-coefficient analysis.
/**:
  ros__parameters:
    profile_name: molecular_pump
    description: "Maglev molecular pump of seed 002 (Table 2), vertical rotor, rated 350 Hz; symmetric equivalent of the rotation dynamics"
    mass_kg: 10.709                       # m, Table 2
    inertia_radial_kgm2: 0.0795           # J_r, Table 2
    inertia_polar_kgm2: 0.0558            # J_z, Table 2
    bearing_a_m: 0.037607                 # l_b of the symmetric equivalent (header)
    bearing_b_m: 0.037607
    sensor_a_m: 0.037607                  # l_s' = l_b (collocated equivalent, header)
    sensor_b_m: 0.037607
    correction_plane_a_m: 0.05            # ASSUMED: the paper gives no correction planes
    correction_plane_b_m: 0.05
    correction_radius_m: 0.04             # ASSUMED
    position_stiffness_n_per_m: 5.010e5   # k_x of the symmetric equivalent (header)
    current_stiffness_n_per_a: 92.51      # k_i of the symmetric equivalent (header)
    axial_position_stiffness_n_per_m: 3.0e5   # ASSUMED (the paper studies the radial bearings only)
    axial_current_stiffness_n_per_a: 300.0    # ASSUMED
    control_rate_hz: 10000.0              # ASSUMED: not given; a 10 kHz DSP loop (one-sample delay)
    amplifier_bandwidth_hz: 142.1         # g_a = A_a/(T_a s + 1), T_a = 1.12 ms (Table 2): 1/(2π T_a)
    current_limit_a: 1.0                  # ASSUMED: control current up to the bias I_a = 1 A (Table 2)
    displacement_counts_per_m: 6.825e6    # k_s, Table 2, read as the sensor+ADC gain [counts/m]
    current_counts_per_a: 8192.0          # ASSUMED
    adc_bits: 16
    sensor_gain: 1.0
    backup_clearance_m: 5.0e-5            # ASSUMED: half the nominal air gap s_0 = 0.1 mm (Table 2)
    axial_backup_clearance_m: 2.5e-4      # ASSUMED
    air_gap_m: 1.0e-4                     # s_0 = 0.1 mm, Table 2
    axial_air_gap_m: 5.0e-4               # ASSUMED: twice the axial backup clearance
    # Backup bearing (retainer): a duplex pair of 15-degree angular-contact ball bearings at each bearing plane, the
    # usual AMB touchdown arrangement (it takes radial and thrust loads), here 7006 (ASSUMED: 30 mm bore, 14 balls
    # of 7.14 mm on a 42.5 mm pitch circle; the paper gives none). Hertz point contact (Harris & Kotzalas, Rolling
    # Bearing Analysis, 5th ed., vol. 1 ch. 6-7, with Hamrock-Brewe's fits for the ellipticity and elliptic
    # integrals; steel, E' = 2.28e11 Pa; groove conformity 0.52 at both races): ball load Q = K_n d_n^1.5, K_n =
    # 8.91e9 N/m^1.5 (inner and outer contact in series). Stribeck's most-loaded ball, Q = 5 F_r / (Z cos a), with
    # d_n = d_r cos a gives per bearing F_r = (Z K_n cos^2.5 a / 5) d_r^1.5; the pair carries twice that: N = K
    # d_r^1.5, K = 2 Z K_n cos^2.5 a / 5 = 4.57e10 N/m^1.5 (tangent 1.5 K^(2/3) F^(1/3): 8.9e7 at 0.1 kN, 1.9e8 at 1
    # kN, 2.8e8 at 3 kN, 4.1e8 at 10 kN [N/m]). The exact zero-clearance load integral (J_r(0.5) = 0.2288 instead of
    # 1/5) would make it 15 % stiffer, the series compliance of journal, rings and housing softer. The thrust face
    # uses the same law and K (ASSUMED). Damping: N = K d^1.5 + eta d^(1/4) d' (Tsuji, Tanaka & Ishida 1992), which
    # gives one restitution at every impact speed; eta follows from the ASSUMED restitution e = 0.94
    # (amb_plant.simulator.hertz_damping_ratio), that of the linear 3e8 N/m, 2e3 N s/m contact this replaced. Never
    # tensile (amb_plant.kernels).
    backup_hertz_constant_n_per_m1_5: 4.57e10
    backup_restitution: 0.94
    contact_friction: 0.1                 # ASSUMED: steel journal sliding on the inner race (simulator docstring)
    gravity_m_s2: 9.81
    gravity_direction: [0.0, 0.0, -1.0]   # vertical rotor, end B down (molecular pumps hang the rotor on its axis)
    rated_speed_hz: 350.0                 # §4.2
    # §5.2: white noise of power 3e-12 on the rotation outputs (read as variance [rad²], σ_α = 1.73 µrad).
    # Per sensor: σ_s = σ_α (l_sA + l_sB)/√2 = 9.2e-8 m (α = (y_sA − y_sB)/(l_sA + l_sB)).
    sensor_noise_m: 9.2e-8
    coil_resistance_ohm: 1.0              # ASSUMED, for the AC loss proxy only
    pid:                                  # g_c = K_p + K_d s/(T_f s + 1) + K_i/s in the paper's units,
      kp: 11083.6                         # times k_s·A_a = 6.825e6 × 2.32e-4 = 1583.4 A/m:  K_p = 7
      ki: 15834.0                         # K_i = 10
      kd: 22.168                          # K_d = 0.014
      derivative_filter_hz: 1200.3        # T_f = 1.326e-4 s -> 1/(2π T_f)
    axial_pid:                            # ASSUMED (levitates the 10.7 kg rotor against gravity)
      kp: 5000.0
      ki: 40000.0
      kd: 10.0
      derivative_filter_hz: 1200.0
    # Seed 002 raw values (Table 2) for the complex-coefficient analysis (cross_feedback.py).
    seed002:
      l_ma_m: 0.01433
      l_mb_m: 0.10593
      l_sa_m: 0.01597
      l_sb_m: 0.12793
      k_ia_n_per_a: 163.0
      k_ib_n_per_a: 37.0
      k_sa_n_per_m: 8.224e5
      k_sb_n_per_m: 1.112e5
      s_i: 0.595
      k_s: 6.825e6                        # sensor gain (paper units)
      a_a: 2.32e-4                        # amplifier gain A_a
      t_a_s: 1.12e-3                      # amplifier filter T_a
      kp: 7.0
      kd: 0.014
      ki: 10.0
      t_f_s: 1.326e-4
    # Adaptive speed estimator (eq 11-15, Table 2).
    speed_estimator:
      epsilon: 2.0                        # ε [rad/s], convergence speed (notch bandwidth)
      theta_rad: 0.0                      # θ, phase-shift angle (§5.1: 0 is best)
      k_e: 4.0                            # k_e [1/s], integration coefficient of eq 14-15
    # Filtered cross-feedback (eq 16, Table 1); gains in the paper's controller units, ×k_s·A_a.
    cross_feedback:
      enabled: false
      speed_source: estimator             # no speed sensor (angle_sensor below)
      xi: 0.707                           # ξ, Table 2
      omega_l_hz: 80.0                    # ω_l, Table 1
      k_l: 0.0075                         # K_L, Table 1 (K_L·Ω̃, Ω̃ in Hz)
      gain_scale_a_per_m: 1583.4          # k_s·A_a: paper controller units -> A/m
    # ---------------------------------------------------------------- the rotor-angle sensor (amb_common.angle_sensing)
    # None: seed 002's pump runs without a speed sensor (title, §1: the motor's Hall sensors are disturbed by the
    # drive's voltage and current, so the method uses none); its controller gets the speed from the adaptive
    # estimator (eq 11-15, speed_source: estimator above), nothing else.  The "actual speed" Fig 15 compares with is
    # a reference the paper does not name; here it is the plant's true speed, which only the analysis reads.
    angle_sensor:
      kind: none
