# Measured control currents in the bearing coils (amplifier outputs) at one control step,
# quantised by the current ADC. Differential control current per axis (bias excluded).
std_msgs/Header header
uint64 step            # control-step index k
float64 i_xa_a         # bearing A, x axis [A]
float64 i_xb_a         # bearing B, x axis [A]
float64 i_ya_a         # bearing A, y axis [A]
float64 i_yb_a         # bearing B, y axis [A]
float64 i_z_a          # axial bearing [A]
