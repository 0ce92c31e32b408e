"""What ``/policy/status`` and ``/diagnostics`` say, without ROS: the node copies these into messages.

``status_report`` gathers the controller's state and counters and the tick statistics into the
fields of ``m3imic_msgs/PolicyStatus``; ``diagnostics`` grades them (OK / WARN / ERROR) and lists
the key-value pairs of the ``m3imic_controller: policy`` diagnostic status, which monitors and
``bench/bench_policy.py`` read by key.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

from m3imic_controller.tick_scheduler import TickScheduler


@dataclass
class StatusReport:
    """The fields of ``PolicyStatus`` (``stamp``: its header stamp, node time)."""

    stamp: float
    state: str
    modality: str
    reference_age: float  # s; -1 before any reference of the active modality
    state_age: float  # s; -1 before both joint state and IMU have arrived
    reference_latency: float  # s; -1 likewise
    tick_period_mean: float
    tick_period_max: float
    compute_time_mean: float
    compute_time_p99: float
    compute_time_max: float
    ticks: int
    missed_ticks: int
    dropped_references: int
    invalid_inputs: int
    message: str

    def message_fields(self) -> dict[str, object]:
        """Every field but the stamp, by its ``PolicyStatus`` name."""
        out = asdict(self)
        del out["stamp"]
        return out


def status_report(sched: TickScheduler, now: float) -> StatusReport:
    ctl = sched.ctl
    age, lat = ctl.reference_age(now), ctl.reference_latency(now)
    message = ctl.sm.reason + (f"; last problem: {ctl.last_problem}" if ctl.last_problem else "")
    if sched.held_ticks:
        message += (
            f"; {sched.held_ticks} ticks held for a lagging reference (lockstep_reference_wait), "
            f"{sched.held_timeouts} ran out"
        )
    if ctl.held_reference_ticks:
        message += (
            f"; {ctl.held_reference_ticks} ticks tracked a stale reference held "
            f"(reference_hold_timeout {ctl.cfg.reference_hold_timeout:g} s)"
        )
    return StatusReport(
        stamp=now,
        state=ctl.sm.state.value,
        modality=ctl.modality,
        reference_age=float(age) if math.isfinite(age) else -1.0,
        state_age=ctl.state_age(now),
        reference_latency=float(lat) if math.isfinite(lat) else -1.0,
        **sched.stats.summary(),
        ticks=sched.stats.ticks,
        missed_ticks=sched.stats.missed,
        dropped_references=ctl.dropped_references,
        invalid_inputs=ctl.invalid_inputs,
        message=message,
    )


def diagnostics(
    sched: TickScheduler, s: StatusReport, executor: str, switch_interval: float
) -> tuple[str, str, dict[str, str]]:
    """(level, message, values): ERROR in DAMPING; WARN in WAIT / RAMP, with missed ticks or with
    a compute p99 over half the period; OK otherwise."""
    ctl = sched.ctl
    if s.state == "DAMPING":
        level = "ERROR"
    elif s.state in ("WAIT", "RAMP") or s.missed_ticks or s.compute_time_p99 > 0.5 * sched.s.period:
        level = "WARN"
    else:
        level = "OK"
    values = {
        "state": s.state,
        "modality": s.modality,
        "enabled": str(ctl.sm.enabled),
        "e-stop": ",".join(ctl.sm.estop_sources()) or "none",
        "reference_age": f"{s.reference_age:.3f}",
        "reference_latency": f"{s.reference_latency:.3f}",
        "ticks": str(s.ticks),
        "missed_ticks": str(s.missed_ticks),
        "tick_period_mean": f"{s.tick_period_mean:.5f}",
        "tick_period_max": f"{s.tick_period_max:.5f}",
        "compute_time_p99": f"{s.compute_time_p99:.6f}",
        "compute_time_max": f"{s.compute_time_max:.6f}",
        "dropped_references": str(s.dropped_references),
        "invalid_inputs": str(s.invalid_inputs),
        "drop_reasons": ", ".join(f"{k}={v}" for k, v in sorted(ctl.drop_reasons.items()))
        or "none",
        "policy": ctl.runner.source,
        "inference_backend": ctl.runner.backend,
        "last_problem": ctl.last_problem or "none",
        "prewarms": str(sched.prewarms),
        "prewarm_misses": str(sched.prewarm_misses),
        "deferred_references": str(sched.deferred_references),
        "deferred_states": str(sched.deferred_states),
        "reference_thread": str(sched.s.reference_thread),
        "executor": executor,
        "gil_switch_interval": f"{switch_interval:.6f}",
    }
    return level, f"{s.state}: {ctl.sm.reason}", values
