# Controller health and mode, published when it changes and periodically.
std_msgs/Header header
uint64 step            # control-step index k
bool fault             # true while the controller commands zero current
string reason          # why (empty when healthy), e.g. "displacement stale for 0.012 s"
string mode            # active control mode, e.g. "pid", "pid+zorc"
