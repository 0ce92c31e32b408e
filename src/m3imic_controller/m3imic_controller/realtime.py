"""Real-time scheduling of the policy node's threads (Linux SCHED_FIFO), without ROS.

A deployed controller runs under SCHED_FIFO so that other processes cannot delay a tick. The
functions return what they did or why not, for the node to log; none raises for want of
permission (the node then runs under normal scheduling, as the parameter docs say).
"""

from __future__ import annotations

import os
import threading


def set_process_realtime(prio: int) -> tuple[bool, str]:
    """SCHED_FIFO ``prio`` for the calling (executor) thread and ``prio - 1`` for every other thread
    of the process. The middleware's threads, started by ``rclpy.init``, must be lifted too: left at
    normal priority they are starved by the machine's other processes while holding locks the
    executor waits for (priority inversion, seen as 50-130 ms stalls on a loaded machine). No thread
    here spins: they run only when a timer or a message wakes them. Returns (applied, message)."""
    me = threading.get_native_id()
    low = max(1, prio - 1)
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(prio))
        others = 0
        for tid in (int(t) for t in os.listdir("/proc/self/task")):
            if tid != me:
                os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(low))
                others += 1
    except (PermissionError, OSError, AttributeError) as e:
        return False, (
            f"realtime_priority {prio} not (fully) applied ({e}); running with normal scheduling"
        )
    return True, f"SCHED_FIFO: executor thread priority {prio}, {others} middleware threads {low}"


def set_thread_realtime(prio: int) -> str:
    """SCHED_FIFO ``prio`` for the calling thread; '' or why it was not applied."""
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(prio))
    except (PermissionError, OSError, AttributeError) as e:
        return f"SCHED_FIFO {prio} not applied ({e})"
    return ""
