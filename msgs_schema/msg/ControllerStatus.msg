# The controller's diagnostics, published every status period on /controller/status.

# stamp: sim (or wall) time of the last sample processed, s.
std_msgs/Header header

# Index of the last sample processed (no unit).
uint64 index

# "active" (feedback running), "ramping" (gain ramping in), "safe" (safe output: zero force and
# torque, filters held), "inactive" (lifecycle not active).
string state

# Gain applied to the feedback commands, from 0 to 1 while ramping in (no unit).
float64 gain

# Counters since activation (no unit): samples with a non-finite sensor value; samples whose
# sensor input was missing or stale; entries into the safe state; samples whose command was
# clipped at a limit; index gaps, duplicated and disordered sensor samples.
uint64 nonfinite_inputs
uint64 missing_inputs
uint64 safe_entries
uint64 saturations
uint64 index_gaps
uint64 duplicates
uint64 disordered
