# The thesis rig's measurements (seed 000), as printed, for `calibrate_rig --validate` (amb_balancing.validation).
# role: fitted   = a declared measurement of calibrate_rig's default fit (the PID-only data);
#       predicted = never seen by any fit: the model's value is a prediction.
# value: one number, or [lo, hi] for a band.  tolerance: in the row's unit, or "25%" of the value.
# Where a figure depends on the rotor's own residual unbalance at a phase nobody knows (the rows with added or
# correction masses), the model gives the range over that phase and the row passes if the rig's value is within
# tolerance of the range.
source: "seed 000 (thesis, NUAA 2019); seeds README 'Rig measurements' and 'validation set'"
rows:
  # ---------------------------------------------------------------- fitted (calibrate_rig's declared data)
  - {id: s0_peak.xa, figure: "§5.3 under Table 5.3 (~1252)", quantity: S0 peak xa, unit: dB, value: 8.0, tolerance: 0.1, role: fitted}
  - {id: s0_peak.xb, figure: "§5.3 under Table 5.3", quantity: S0 peak xb, unit: dB, value: 10.1, tolerance: 0.1, role: fitted}
  - {id: s0_peak.ya, figure: "§5.3 under Table 5.3", quantity: S0 peak ya, unit: dB, value: 11.0, tolerance: 0.1, role: fitted}
  - {id: s0_peak.yb, figure: "§5.3 under Table 5.3", quantity: S0 peak yb, unit: dB, value: 10.8, tolerance: 0.1, role: fitted}
  - {id: s0_peak.z, figure: "§5.3 under Table 5.3", quantity: S0 peak z, unit: dB, value: 13.3, tolerance: 0.1, role: fitted}
  - {id: pid_ixb.1x, figure: "Fig 3.10a (~718)", quantity: "i_xB 1x, PID, 250 Hz", unit: dB, value: 2.8, tolerance: 0.5, role: fitted}
  - {id: pid_ixb.3x, figure: "Fig 3.10a", quantity: "i_xB 3x, PID", unit: dB, value: -12.5, tolerance: 0.5, role: fitted}
  - {id: pid_ixb.5x, figure: "Fig 3.10a", quantity: "i_xB 5x, PID", unit: dB, value: -15.8, tolerance: 0.5, role: fitted}
  - {id: pid_ixb.7x, figure: "Fig 3.10a", quantity: "i_xB 7x, PID", unit: dB, value: -14.7, tolerance: 0.5, role: fitted}
  # ---------------------------------------------------------------- predicted: S0 (Fig 5.8, Table 4.1)
  - {id: s0_band.xa, figure: "§4.3 on Fig 5.8 (~1035)", quantity: S0 peak frequency xa, unit: Hz, value: [70.0, 100.0], tolerance: 15.0, role: predicted}
  - {id: s0_band.xb, figure: "§4.3 on Fig 5.8", quantity: S0 peak frequency xb, unit: Hz, value: [70.0, 100.0], tolerance: 15.0, role: predicted}
  - {id: s0_band.ya, figure: "§4.3 on Fig 5.8", quantity: S0 peak frequency ya, unit: Hz, value: [70.0, 100.0], tolerance: 15.0, role: predicted}
  - {id: s0_band.yb, figure: "§4.3 on Fig 5.8", quantity: S0 peak frequency yb, unit: Hz, value: [70.0, 100.0], tolerance: 15.0, role: predicted}
  - {id: s0_phase.xa, figure: "Table 4.1 (~1044)", quantity: S0 phase at 250 Hz xa, unit: deg, value: 0.0, tolerance: 3.0, role: predicted}
  - {id: s0_phase.ya, figure: "Table 4.1", quantity: S0 phase at 250 Hz ya, unit: deg, value: 1.0, tolerance: 3.0, role: predicted}
  - {id: s0_phase.xb, figure: "Table 4.1", quantity: S0 phase at 250 Hz xb, unit: deg, value: 2.0, tolerance: 3.0, role: predicted}
  - {id: s0_phase.yb, figure: "Table 4.1", quantity: S0 phase at 250 Hz yb, unit: deg, value: 0.0, tolerance: 3.0, role: predicted}
  # ---------------------------------------------------------------- predicted: the 250 Hz experiment (ch. 3)
  - {id: waveform.pid, figure: "Fig 3.9 text (~715)", quantity: "i_xB amplitude, PID", unit: A, value: 0.7, tolerance: 25%, role: predicted}
  - {id: waveform.crc, figure: "Fig 3.9 text", quantity: "i_xB amplitude, +CRC", unit: A, value: 0.4, tolerance: 25%, role: predicted}
  - {id: waveform.zorc, figure: "Fig 3.9 text", quantity: "i_xB amplitude, +ZORC", unit: A, value: 0.2, tolerance: 25%, role: predicted}
  - {id: crc_ixb.1x, figure: "Fig 3.10b (~718)", quantity: "i_xB 1x, CRC", unit: dB, value: -12.7, tolerance: 6.0, role: predicted}
  - {id: crc_ixb.3x, figure: "Fig 3.10b", quantity: "i_xB 3x, CRC", unit: dB, value: -16.1, tolerance: 6.0, role: predicted}
  - {id: crc_ixb.5x, figure: "Fig 3.10b", quantity: "i_xB 5x, CRC", unit: dB, value: -15.8, tolerance: 6.0, role: predicted}
  - {id: crc_ixb.7x, figure: "Fig 3.10b", quantity: "i_xB 7x, CRC", unit: dB, value: -15.1, tolerance: 6.0, role: predicted}
  - {id: zorc_ixb.1x, figure: "Fig 3.10c (~718)", quantity: "i_xB 1x, ZORC", unit: dB, value: -40.0, tolerance: 6.0, role: predicted}
  - {id: zorc_ixb.3x, figure: "Fig 3.10c", quantity: "i_xB 3x, ZORC", unit: dB, value: -56.7, tolerance: 6.0, role: predicted}
  - {id: zorc_ixb.5x, figure: "Fig 3.10c", quantity: "i_xB 5x, ZORC", unit: dB, value: -48.4, tolerance: 6.0, role: predicted}
  - {id: zorc_ixb.7x, figure: "Fig 3.10c", quantity: "i_xB 7x, ZORC", unit: dB, value: -48.8, tolerance: 6.0, role: predicted}
  # ---------------------------------------------------------------- predicted: the balancing experiment (ch. 4)
  - {id: orbit.delivered, figure: "Fig 4.5a (~1031)", quantity: "radial displacement amplitude, 250 Hz, as delivered", unit: um, value: 30.0, tolerance: 25%, role: predicted}
  - {id: orbit.masses, figure: "Fig 4.5b (~1031)", quantity: "radial displacement amplitude, 250 Hz, with the added masses", unit: um, value: 90.0, tolerance: 25%, role: predicted}
  - {id: masses_current.pid, figure: "Fig 4.6a (~1052)", quantity: "control current amplitude with the masses, PID (max over channels)", unit: A, value: [1.0, 2.0], tolerance: 25%, role: predicted}
  - {id: masses_current.notch, figure: "Fig 4.6b", quantity: "control current amplitude with the masses, +notch (max over channels)", unit: A, value: [0.2, 1.0], tolerance: 25%, role: predicted}
  - {id: masses_current.zorc, figure: "Fig 4.8b (~1054)", quantity: "largest control current with the masses, +ZORC", unit: A, value: 1.0, tolerance: 25%, role: predicted}
  - {id: masses_ixb.pid, figure: "Fig 4.7 text (~1052)", quantity: "i_xB 1x with the masses, PID", unit: dB, value: -5.0, tolerance: 6.0, role: predicted}
  - {id: masses_ixb.notch, figure: "Fig 4.7 text", quantity: "i_xB 1x with the masses, +notch", unit: dB, value: -30.0, tolerance: 6.0, role: predicted}
  - {id: runup_current.10hz, figure: "Fig 4.10 text (~1103)", quantity: "1x i_xA/i_xB at 10 Hz, before balancing", unit: A, value: 0.7, tolerance: 25%, role: predicted}
  - {id: runup_current.before, figure: "Fig 4.10 text", quantity: "1x i_xA/i_xB above 90 Hz, before balancing", unit: A, value: 1.1, tolerance: 25%, role: predicted}
  - {id: runup_current.after, figure: "Fig 4.10 text", quantity: "1x i_xA/i_xB above 90 Hz, after balancing", unit: A, value: 0.3, tolerance: 25%, role: predicted}
  - {id: runup_displacement.10hz, figure: "Fig 4.11 text (~1110)", quantity: "1x x_sA/x_sB at 10 Hz, before balancing", unit: um, value: [80.0, 120.0], tolerance: 25%, role: predicted}
  - {id: runup_displacement.before, figure: "Fig 4.11 text", quantity: "1x x_sA/x_sB settled (top speed), before balancing", unit: um, value: 30.0, tolerance: 25%, role: predicted}
  - {id: runup_displacement.after, figure: "Fig 4.11 text", quantity: "1x x_sA/x_sB above 90 Hz, after balancing", unit: um, value: 10.0, tolerance: 25%, role: predicted}
