# Sensor displacement sampled at one control step, as the controller's ADC sees it
# (sensor runout and quantisation included). Coordinates: x horizontal, y vertical (up),
# z along the shaft from end A to end B. Radial values at the sensor planes A and B.
std_msgs/Header header
uint64 step            # control-step index k (sample time = k / control_rate_hz)
float64 x_sa_m         # radial x at sensor plane A [m]
float64 x_sb_m         # radial x at sensor plane B [m]
float64 y_sa_m         # radial y at sensor plane A [m]
float64 y_sb_m         # radial y at sensor plane B [m]
float64 z_m            # axial z [m]
