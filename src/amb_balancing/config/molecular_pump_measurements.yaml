# The molecular pump's measurements (seed 002, Fu, Xu, Li 2024, §5.2-5.3), for
# `calibrate_rig --validate --profile molecular_pump` (amb_balancing.validation, group pump_*).
# role: fitted    = a rig observation the twin was set from: that the rig runs to 350 Hz on Table 1's design bounds
#                   the twin's lag beyond g_a (config/pump_imperfections.yaml: the ASSUMED 0.1 ms eddy lag removed,
#                   amb_controller.cross_feedback.lag_budget), so "no touchdown" is not a prediction;
#       predicted = the rig's figure (§5.3), never seen by anything the pump model was set from (Table 1, Table 2 and
#                   the ASSUMED values of the profile and of config/pump_imperfections.yaml);
#       paper_sim = the paper's own MATLAB simulation (§5.2), a reference: compared with the IDEAL pump (the profile
#                   without imperfections), as the paper's model has none.
# Every run is §5.2's scenario: 1 Hz/s from 20 to 350 Hz, then 350 Hz held; the 2e-5 rad tilt at pi/3 and the
# 3e-12 rad^2 noise on the output; the paper's estimator (eq 11-15, epsilon 2, k_e 4, theta 0) feeding the Table 1
# cross-feedback, no speed sensor.  The rig's twin is the profile with config/pump_imperfections.yaml.
#
# The dBV scale.  The paper's alpha spectra are in dBV of a signal it does not define.  Table 2's k_s = 6.825e6 is the
# gain in eq 18's loop k_i k_s l_s g_c g_a; with A_a = 2.32e-4 it makes k_s A_a = 1583 A/m, so k_s is a sensor + ADC
# gain [counts/m] (read as V/m it would be 6.8 V/um, and A_a 0.23 mA/V), and no volts follow from it.  Neither
# obvious reading works: alpha in rad (0 dBV = 1 rad) puts the rig's precession at 13.6 mrad, beyond the tilt the
# 0.1 mm gap allows (2 s_0 / l_s = 1.8 mrad); alpha through k_s (alpha k_s, or k_s l_s alpha) puts it at 2.0e-9 or
# 1.8e-8 rad, below the seed's own noise (sigma 1.7 urad).  The absolute scale cannot be established from the text,
# so the rows compare the CHANGE with - without cross-feedback (a difference of two levels on one scale, whatever
# it is) and the level left with cross-feedback against the ambient noise ("comparable to ambient noise", §5.2, §5.3).
source: "seed 002 (Fu, Xu, Li 2024) §5.2 simulation, §5.3 experiment; seeds README 'Rig measurements'"
note: >-
  dB scale: seed 002's alpha spectra are in dBV of a signal the text does not define, and Table 2's k_s
  (6.825e6, with A_a a sensor + ADC gain in counts/m) gives no volts (header of
  config/molecular_pump_measurements.yaml), so the absolute -37.34 / -57.24 / -60.11 / -76.15 dBV are not compared:
  the rows compare the CHANGE with - without cross-feedback, and the level left with it over the ambient noise
  (model: peak over the median of its band's Welch PSD, amb_balancing.validation.alpha_level_db).  The one row the
  twin was set from is 'fitted': the rig runs to 350 Hz, which bounds its lag beyond g_a (the ASSUMED eddy lag
  removed); nothing else of the pump is fitted to these data.  paper_sim rows: the paper's own simulation, compared with the ideal pump.
plant_truth: pump_imperfections.yaml      # the rig's twin (relative to this directory)
rows:
  # ---------------------------------------------------------------- the rig (§5.3)
  - {id: pump_estimator.rig, figure: "§5.3, Fig 15", quantity: "max |speed estimate - speed|, 20->350 Hz at 1 Hz/s and the hold (above 50 Hz)", unit: Hz, value: 2.04, tolerance: 25%, role: predicted}
  - {id: pump_touchdowns.rig, figure: "§5.3 (runs to 350 Hz)", quantity: "touchdowns on the run-up with cross-feedback (bounds the twin's lag)", unit: count, value: 0.0, tolerance: 0.0, role: fitted}
  - {id: pump_change.precession.rig, figure: "§5.3, Fig 16", quantity: "alpha at the precession frequency, with - without cross-feedback, 350 Hz (-37.34 -> -60.11 dBV)", unit: dB, value: -22.77, tolerance: 6.0, role: predicted}
  - {id: pump_change.nutation.rig, figure: "§5.3, Fig 16", quantity: "alpha at the nutation frequency, with - without cross-feedback, 350 Hz (-57.24 -> -76.15 dBV)", unit: dB, value: -18.91, tolerance: 6.0, role: predicted}
  - {id: pump_level.precession.rig, figure: "§5.3 text", quantity: "alpha precession peak with cross-feedback over the ambient noise, 350 Hz ('comparable')", unit: dB, value: 0.0, tolerance: 6.0, role: predicted}
  - {id: pump_level.nutation.rig, figure: "§5.3 text", quantity: "alpha nutation peak with cross-feedback over the ambient noise, 350 Hz ('comparable')", unit: dB, value: 0.0, tolerance: 6.0, role: predicted}
  # ---------------------------------------------------------------- the paper's own simulation (§5.2), on the ideal pump
  - {id: pump_estimator.sim, figure: "§5.2, Fig 13", quantity: "max |speed estimate - speed| (paper's simulation)", unit: Hz, value: 1.48, tolerance: 25%, role: paper_sim}
  - {id: pump_change.precession.sim, figure: "§5.2, Fig 14", quantity: "alpha precession, with - without cross-feedback (-46.46 -> -87.64 dBV, paper's simulation)", unit: dB, value: -41.18, tolerance: 6.0, role: paper_sim}
  - {id: pump_change.nutation.sim, figure: "§5.2, Fig 14", quantity: "alpha nutation, with - without cross-feedback (-68.73 -> -84.04 dBV, paper's simulation)", unit: dB, value: -15.31, tolerance: 6.0, role: paper_sim}
  - {id: pump_level.precession.sim, figure: "§5.2 text", quantity: "alpha precession peak with cross-feedback over the ambient noise ('comparable', paper's simulation)", unit: dB, value: 0.0, tolerance: 6.0, role: paper_sim}
  - {id: pump_level.nutation.sim, figure: "§5.2 text", quantity: "alpha nutation peak with cross-feedback over the ambient noise ('comparable', paper's simulation)", unit: dB, value: 0.0, tolerance: 6.0, role: paper_sim}
