# Discrete events of the simulated rig.
uint8 TOUCHDOWN=1      # the rotor touched a backup bearing
uint8 LIFTOFF=2        # the rotor left all backup bearings
uint8 SATURATION=3     # a coil current command exceeded the amplifier limit and was clipped
uint8 SATURATION_END=4 # the commands are back inside the limit
uint8 MASS_CHANGED=5   # a mass was attached to or removed from the rotor
std_msgs/Header header
uint64 step            # control-step index k at which the event happened
uint8 kind             # one of the constants above
string channel         # which bearing / channel ("A", "B", "xa", "yb", "z", ...)
float64 value          # event-specific value in SI units (penetration [m], command [A], mass [kg])
string description     # human-readable description
