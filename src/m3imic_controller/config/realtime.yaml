# policy_node on a robot computer: the scheduling that met the 50 Hz goals (compute p99 < 1 ms, period
# jitter p99 < 1 ms) on two cores shared with a training run (README "Benchmark"). Load it after params.yaml:
#   ros2 run m3imic_controller policy_node --ros-args --params-file params.yaml --params-file realtime.yaml
# realtime_priority needs CAP_SYS_NICE (or an rtprio limit for the user); without it the node warns and
# runs under normal scheduling.
policy_node:
  ros__parameters:
    realtime_priority: 50        # SCHED_FIFO for the executor thread; middleware threads one below
    prewarm_lead: 0.006          # s: the first robot state 1-6 ms before a tick runs its network early (warm
                                 #    caches); at least the state period + 1 ms (here 200 Hz: 5 + 1 ms)
    encode_on_arrival: true      # encode each reference window when it arrives, not in the tick
    reference_thread: true       # ... on a worker thread beside the tick (FIFO one below the executor)
    gil_switch_interval: 0.0001  # s: a due tick waits at most this long for the worker to yield Python
