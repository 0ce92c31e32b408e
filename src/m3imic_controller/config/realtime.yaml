# policy_node on a robot computer: the scheduling that met the 50 Hz goals for all three modalities in
# one 5-min run each (compute p99 0.86-0.96 ms, period jitter p99 0.14-0.26 ms) on two cores shared with
# a training run (README "Benchmark"; there: the missed ticks left are freezes of the
# whole VM, seen by a FIFO witness on every CPU). Load it after params.yaml:
#   ros2 run m3imic_controller policy_node --ros-args --params-file params.yaml --params-file realtime.yaml
# realtime_priority needs CAP_SYS_NICE (or an rtprio limit for the user); without it the node warns and
# runs under normal scheduling.
policy_node:
  ros__parameters:
    realtime_priority: 50        # SCHED_FIFO for the executor thread; middleware threads one below
    prewarm_lead: 0.006          # s: the first robot state 1-6 ms before a tick runs its network early (warm
                                 #    caches), later ones its fall check and proprioception; at least the state
                                 #    period + 1 ms (here 200 Hz: 5 + 1 ms; a G1's 500 Hz low state: 0.003)
    encode_on_arrival: true      # encode each reference window when it arrives, not in the tick
    reference_guard: 0.003       # s: a window arriving less than this before a tick is encoded after it
