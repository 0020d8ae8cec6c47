# A block of consecutive, evenly spaced samples of one or more named channels.
# Every et-isolation data topic carries this type (a block of one sample in the closed loop).

# stamp: time of the first sample in the block (sim time in lockstep, wall time in realtime), s.
# frame_id: the instrument or node that produced the block, e.g. "hoqi".
std_msgs/Header header

# Index of the first sample in the block, counted from 0 at the start of the run (no unit).
# Consecutive blocks on a topic continue the count with no gap; a receiver counts gaps,
# duplicates and disorder from it.
uint64 first_index

# Sample rate of the block, Hz.
float64 sample_rate_hz

# Name of each channel, e.g. ["x", "theta"]; one entry per channel.
string[] channels

# SI unit of each channel, same order as channels, e.g. ["m", "rad"], ["N", "N m"].
string[] units

# Number of samples of each channel in this block (n).
uint32 samples_per_channel

# The samples, sample-major: data[i * len(channels) + c] is sample first_index + i of channel c,
# in the unit units[c].  len(data) = n * len(channels).
float64[] data
