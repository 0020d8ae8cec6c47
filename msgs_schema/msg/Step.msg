# The lockstep handshake: the runner publishes a step on /sim/step; the node that closes the
# loop (the controller) answers on /sim/ack with the same index once its command for that
# sample is published; the recorder answers on /sim/recorded with the last index it wrote.

# stamp: sim time of the sample, index / fs, s.
std_msgs/Header header

# Sample index this step (or acknowledgement) is about (no unit).
uint64 index

# Name of the node that sent it.
string node
