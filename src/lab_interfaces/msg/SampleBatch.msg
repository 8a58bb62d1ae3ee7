# A block of consecutive samples of one internal stream of the twin (lockstep sim time).
# Sample k has sim time k / rate_hz; header.stamp is the time of sample first_index.
# Each field of `channels` holds `count` samples of 3 components each, row-major:
# values[i*3 + c] is component c of sample first_index + i for channel j at offset
# j * count * 3. The channel names say what is in it (e.g. "angular_rate", unit rad/s).
# A channel left out of a non-empty batch is zero throughout it (labtwin.batch_channels).
std_msgs/Header header
float64 rate_hz
uint64 first_index
uint32 count
string[] channels
string[] units
float64[] values
