# Plant truth of the rig, written by calibrate_rig: command_delay.xa, command_delay.xb, command_delay.ya, command_delay.yb, command_delay.z
# fitted to s0_peak.xa, s0_peak.xb, s0_peak.ya, s0_peak.yb, s0_peak.z; rms residual 0.0000 dB.
#   command_delay.xa = 0.000238954 ± 1.3e-06 s (range 0..0.001)
#   command_delay.xb = 0.000370794 ± 1.5e-06 s (range 0..0.001)
#   command_delay.ya = 0.000433746 ± 1.7e-06 s (range 0..0.001)
#   command_delay.yb = 0.000420846 ± 2.1e-06 s (range 0..0.001)
#   command_delay.z = 0.000920523 ± 2.3e-06 s (range 0..0.001)
imperfections:
  amplifier:
    command_delay_s:
    - 0.000238954
    - 0.000370794
    - 0.000433746
    - 0.000420846
    - 0.000920523
