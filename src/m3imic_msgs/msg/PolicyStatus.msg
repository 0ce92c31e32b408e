# Status of the policy / controller node, published periodically.

std_msgs/Header header

# Controller state: WAIT (no robot state or reference yet), RAMP (moving to
# the default pose), STANDBY (holding the default pose), TRACKING (policy
# running), DAMPING (zero-torque damping / e-stop).
string state

# Active reference modality: "robot", "human" or "ee".
string modality

# Age of the reference in use: now - header.stamp of the latest reference [s].
float64 reference_age

# Age of the robot state in use: now - the older stamp of the newest
# /joint_states and /imu [s]; -1 before both have arrived.
float64 state_age

# End-to-end latency of the reference in use: reference_age plus the
# source's source_latency (a live rig's input age and preview delay) [s].
float64 reference_latency

# Measured control-loop tick period, mean and maximum [s] (0.02 nominal).
float64 tick_period_mean
float64 tick_period_max

# Policy compute time per tick (observation + inference), mean, 99th
# percentile and maximum [s].
float64 compute_time_mean
float64 compute_time_p99
float64 compute_time_max

# Control ticks since start [count].
uint64 ticks

# Ticks that started later than one full period after the previous one [count].
uint64 missed_ticks

# Reference messages rejected or superseded before use [count].
uint64 dropped_references

# Inputs rejected as invalid (wrong sizes, NaN, unknown joints) [count].
uint64 invalid_inputs

# Free-form human-readable detail (last error, reason for state).
string message
