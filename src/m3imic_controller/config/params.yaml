# policy_node parameters (ros2 run m3imic_controller policy_node --ros-args --params-file <this>)
# Every value here is the node's default unless commented otherwise; see README.md.
policy_node:
  ros__parameters:
    policy: ""                       # '' = the shipped m3imic_core/policies/default.safetensors
    policy_sha256: ""                # hex SHA-256 the policy file must have ('' = not pinned)
    estop_latch_file: ""             # e.g. ~/.ros/m3imic/estop.json: the E-stop survives a restart; '' = in memory
    modality: robot                  # robot | human | ee; switch at run time: /policy/set_modality
    auto_enable: false               # true: track as soon as STANDBY and a fresh reference (demo only)
    ramp_duration: 3.0               # s, measured pose -> default pose
    blend_duration: 0.5              # s, STANDBY <-> TRACKING
    modality_blend_duration: 0.5     # s, cross-fade of a modality switch
    reference_timeout: 0.2           # s, tracking starts only on a younger reference
    reference_hold_timeout: 1.0      # s, while TRACKING a stale reference is held this long, then STANDBY
    state_timeout: 0.25              # s, older /joint_states or /imu -> DAMPING
    odometry_topic: ""               # pelvis odometry, for a policy with the anchor position error
    reference_future_tolerance: 0.1  # s, clock skew allowed between nodes
    reference_max_age: 1.0           # s, older references are dropped on arrival
    reference_joint_margin: 0.2      # rad outside the joint range before a robot reference is dropped
    reference_max_ee_distance: 2.0   # m from the pelvis before an ee reference is dropped
    fall_max_tilt: 1.0               # rad, pelvis tilt from the IMU; 0 = off
    fall_min_height: 0.3             # m, pelvis height estimated from IMU + joints; 0 = off
    start_max_orientation_error: 0.8 # rad, refuse to start tracking a reference rotated further
    start_max_joint_error: 0.6       # rad, refuse to start on a robot reference farther away
    start_max_ee_error: 0.3          # m, refuse to start on an ee reference farther away
    max_invalid_streak: 10           # consecutive invalid inputs -> DAMPING
    invalid_streak_duration: 0.1     # s, ... and no valid sample of that state stream for this long
    lockstep_reference_wait: 0.0     # s (wall) per tick, use_sim_time: hold a tick until its period's window arrives; 0 = off
    lockstep_first_window_wait: 0.0  # lockstep: hold the first tick for the first window, at most this long [s]; bringup: 10
    status_rate: 10.0                # Hz, /policy/status (wall clock)
    diagnostics_rate: 1.0            # Hz, /diagnostics (wall clock)
    stats_window: 500                # ticks in the status statistics
    inference_backend: numpy         # numpy: the network in NumPy (checked against torch at load); torch: m3imic_core.torch_policy
    torch_threads: 1
    realtime_priority: 0             # SCHED_FIFO priority (1-99) of the control thread; 0 = off
    encode_on_arrival: false         # true: encode reference windows in their callback, not in the tick
    reference_thread: false          # true: reference callbacks on a second executor thread (encoder beside the tick)
    gil_switch_interval: 0.0         # s, Python's thread switch interval; 0 = Python's 5 ms (with reference_thread: 0.0001)
    prewarm_lead: 0.0                # s: state messages this long before a tick run its network / fall check /
                                     #    proprioception ahead (warm caches, less in the tick); 0 = off
    reference_guard: 0.0             # s: a reference arriving less than this before a tick is handled after it; 0 = off
    executor: events                 # rclpy.experimental.EventsExecutor (C++ loop; ~60 % less executor CPU) or single_threaded
    trace_observations: true
    timing_log: ""
