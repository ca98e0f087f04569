# Identified unbalance and the correction computed by the balancing node.
# Angles are in the rotor frame, measured from the rotor-angle zero in the direction of rotation.
std_msgs/Header header
string method                  # "zorc", "notch", "influence", "influence_two_speed"
float64 speed_hz               # speed the identification ran at [Hz]
float64 unbalance_a_kgm        # identified unbalance at correction plane A, magnitude [kg m]
float64 unbalance_a_angle_rad  # its angle [rad]
float64 unbalance_b_kgm        # identified unbalance at correction plane B [kg m]
float64 unbalance_b_angle_rad
float64 correction_a_kg        # correction mass to add on plane A [kg]
float64 correction_a_angle_rad
float64 correction_b_kg        # correction mass to add on plane B [kg]
float64 correction_b_angle_rad
float64 radius_m               # correction radius [m]
