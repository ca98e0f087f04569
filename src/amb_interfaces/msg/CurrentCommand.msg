# Coil control-current commands computed by the controller for control step k.
# The plant applies them (zero-order hold) over the interval [k, k+1).
std_msgs/Header header
uint64 step            # control-step index k this command is for
float64 i_xa_a         # bearing A, x axis [A]
float64 i_xb_a         # bearing B, x axis [A]
float64 i_ya_a         # bearing A, y axis [A]
float64 i_yb_a         # bearing B, y axis [A]
float64 i_z_a          # axial bearing [A]
bool fault             # true: the controller is commanding zero current because of a fault
