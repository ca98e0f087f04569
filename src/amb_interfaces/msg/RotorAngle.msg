# The rotor-angle sensor's reading at one control step (amb_common.angle_sensing: what each kind gives; a reader
# decodes it with that module's decode_kernel, never taking the angle from anywhere else).
std_msgs/Header header
uint64 step            # control-step index k
float64 angle_rad      # the sensed rotor angle, wrapped to [0, 2*pi) [rad]; NaN when the sensor gives none (keyphasor, none)
uint64 revolutions     # completed revolutions (angle_rad + 2*pi*revolutions is the unwrapped angle); keyphasor: pulses
float64 speed_hz       # the sensed rotor speed [Hz] (revolutions per second); NaN when the sensor gives none
uint8 sensor_kind      # 0 ideal, 1 encoder, 2 keyphasor, 3 none (amb_common.angle_sensing.KIND_*)
uint64 pulse_count     # index (encoder) or keyphasor pulses seen
uint64 last_pulse_step # the control step at which the last of them was seen
