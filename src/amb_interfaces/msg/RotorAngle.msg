# Rotor angle from the encoder / Hall sensor at one control step.
std_msgs/Header header
uint64 step            # control-step index k
float64 angle_rad      # rotor angle, wrapped to [0, 2*pi) [rad]
uint64 revolutions     # completed revolutions since start (angle_rad + 2*pi*revolutions is the unwrapped angle)
float64 speed_hz       # rotor speed [Hz] (revolutions per second)
