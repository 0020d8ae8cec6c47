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

# Counters since activation (no unit).
# Samples with a non-finite sensor value.
uint64 nonfinite_inputs
# Samples whose sensor input was missing or stale.
uint64 missing_inputs
# Entries into the safe state.
uint64 safe_entries
# Samples whose command was clipped at a limit.
uint64 saturations
# Sensor samples skipped by a jump in the index (summed over the input topics).
uint64 index_gaps
# Sensor samples received twice.
uint64 duplicates
# Sensor samples that arrived after a later one.
uint64 disordered
