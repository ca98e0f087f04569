# Discrete events of the simulated rig.
uint8 TOUCHDOWN=1      # the rotor touched a backup bearing
uint8 LIFTOFF=2        # the rotor left all backup bearings
uint8 SATURATION=3     # a coil current command or coil current reached the amplifier limit (whoever clipped it)
uint8 SATURATION_END=4 # commands and currents are back inside the limit
uint8 MASS_CHANGED=5   # a mass was attached to or removed from the rotor
uint8 DIVERGED=6       # the divergence guard ended the run (non-finite state, or the rotor beyond an air gap)
uint8 ADC_CLIP=7       # an ADC reading reached the end of its range: it no longer measures (channel 'current:xb')
uint8 ADC_CLIP_END=8   # that ADC is back inside its range
uint8 TRIP=9           # real-time mode: the controller was silent too long, the drive switched off (zero current)
std_msgs/Header header
uint64 step            # control-step index k at which the event happened
uint8 kind             # one of the constants above
string channel         # which bearing / channel ("A", "B", "xa", "yb", "z", ...)
float64 value          # event-specific value in SI units (penetration [m], command [A], mass [kg], reading)
string description     # human-readable description
