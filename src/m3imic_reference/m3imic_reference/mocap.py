"""Live end-effector references from a mocap / VR stream.

A rig streams world poses of the robot's root (pelvis) and of the 5
end-effector links (``m3imic_core.robot.END_EFFECTOR_BODIES``), already
retargeted to the G1 (a VR rig's head/hand/foot trackers mapped and scaled
onto torso, wrist and ankle links is the rig's business). The policy wants
those 5 poses in the reference root frame, H = 10 frames 0.04 s apart.

Live input has no future, so two modes:

``hold``  (zero-order hold) publish the newest complete rig frame as a
          one-frame window; the consumer pads it over its horizon. No added
          latency, but the policy is told the operator will freeze, so it
          cannot anticipate motion.
``delay`` play the stream ``delay`` seconds behind its newest complete
          frame; the buffer then holds the next ``delay`` seconds of input,
          so the window carries ``windows.frames_for_delay(delay)`` true
          future frames (all 10 from 0.36 s), its last frame being the
          newest input. Costs ``delay`` of teleoperation latency on top of
          the input's own age.

A rig frame is *complete* once every link has been seen. Links arriving on
separate topics at different instants are interpolated to common times
(linear position, slerp orientation); times are node-clock receive times
unless the caller passes message stamps.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from m3imic_core import layout, robot
from m3imic_core import rotations as rot
from m3imic_reference import windows

MODES = ("hold", "delay")


def to_root_frame(
    root_pos: np.ndarray, root_quat: np.ndarray, pos: np.ndarray, quat: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """World poses (..., K, 3 / 4) -> poses in the root frame given the root (..., 3 / 4 wxyz)."""
    rq = np.broadcast_to(np.asarray(root_quat)[..., None, :], np.shape(quat))
    p = rot.quat_apply_inverse(rq, np.asarray(pos) - np.asarray(root_pos)[..., None, :])
    q = rot.quat_mul(rot.quat_conjugate(rq), quat)
    q = np.where(q[..., :1] < 0, -q, q)  # one hemisphere: w >= 0
    return p, q


class _LinkTrack:
    """Time-ordered samples of one link, pruned to a time span."""

    def __init__(self, span: float) -> None:
        self.span = span
        self.t: deque[float] = deque()
        self.pos: deque[np.ndarray] = deque()
        self.quat: deque[np.ndarray] = deque()

    def add(self, t: float, pos: np.ndarray, quat: np.ndarray) -> bool:
        if self.t and t < self.t[-1]:
            return False  # out of order: a stream runs forward; drop it
        if self.t and t == self.t[-1]:
            self.pos[-1], self.quat[-1] = pos, quat  # same instant: newest wins
        else:
            self.t.append(t)
            self.pos.append(pos)
            self.quat.append(quat)
        while len(self.t) > 2 and self.t[1] < t - self.span:
            self.t.popleft()
            self.pos.popleft()
            self.quat.popleft()
        return True

    def sample(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pose at ``times`` (clamped to the samples held): lerp position, slerp orientation."""
        t = np.asarray(self.t)
        p = np.asarray(self.pos)
        q = np.asarray(self.quat)
        if len(t) == 1:
            return np.repeat(p, len(times), 0), np.repeat(q, len(times), 0)
        tc = np.clip(times, t[0], t[-1])
        i1 = np.clip(np.searchsorted(t, tc, side="right"), 1, len(t) - 1)
        i0 = i1 - 1
        a = (tc - t[i0]) / np.maximum(t[i1] - t[i0], 1e-12)
        return (1 - a)[:, None] * p[i0] + a[:, None] * p[i1], rot.quat_slerp(q[i0], q[i1], a)

    def velocity(self, times: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
        """World linear and angular velocity at ``times``: the difference of the poses ``h`` before
        and after (the dataset's central difference at 50 fps for ``h`` = 0.02 s), one-sided where
        the samples end, so the newest frame of a hold window has a velocity too."""
        t = np.asarray(self.t)
        if len(t) < 2:
            return np.zeros((len(times), 3)), np.zeros((len(times), 3))
        lo = np.clip(times - h, t[0], t[-1])
        hi = np.clip(times + h, t[0], t[-1])
        span = np.maximum(hi - lo, 1e-6)
        (p0, q0), (p1, q1) = self.sample(lo), self.sample(hi)
        lin = (p1 - p0) / span[:, None]
        ang = rot.quat_to_axis_angle(rot.quat_mul(q1, rot.quat_conjugate(q0))) / span[:, None]
        moving = (hi - lo) > 1e-6
        return lin * moving[:, None], ang * moving[:, None]


@dataclass(frozen=True)
class EeWindow:
    """What one /reference/ee message carries, in NumPy."""

    sample_time: float  # rig time of frames[0], s
    ee_pos: np.ndarray  # (K, 5, 3) in the root frame, m
    ee_quat: np.ndarray  # (K, 5, 4) in the root frame, wxyz
    root_quat: np.ndarray  # (K, 4) root orientation in the (Z-up) world, wxyz
    root_lin_vel: np.ndarray  # (K, 3) root velocity in the world, m/s
    root_ang_vel: np.ndarray  # (K, 3) root angular velocity in the world, rad/s


class LiveEndEffectors:
    """Buffer of live link poses and the window rule (hold / delay).

    Args:
        root_link: input name of the root (pelvis) link.
        ee_links: input names of the 5 end-effector links, in
            ``robot.END_EFFECTOR_BODIES`` order.
        mode: ``"hold"`` or ``"delay"``.
        delay: seconds the ``delay`` mode plays behind the input.
        stale_timeout: no window once the newest complete frame is older than
            this (s); 0 never goes stale (a hand-typed single frame is held
            for ever).
    """

    def __init__(
        self,
        root_link: str = robot.ROOT_BODY,
        ee_links: Sequence[str] = robot.END_EFFECTOR_BODIES,
        mode: str = "hold",
        delay: float = layout.FRAME_DT * (layout.HORIZON - 1),
        stale_timeout: float = 0.5,
        frame_dt: float = windows.FRAME_DT,
    ) -> None:
        if mode not in MODES:
            raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
        if len(ee_links) != len(robot.END_EFFECTOR_BODIES):
            raise ValueError(
                f"need {len(robot.END_EFFECTOR_BODIES)} end-effector links "
                f"({', '.join(robot.END_EFFECTOR_BODIES)}), got {list(ee_links)}"
            )
        if root_link in ee_links or len(set(ee_links)) != len(ee_links):
            raise ValueError(
                f"root link {root_link!r} and end-effector links {list(ee_links)} must all differ"
            )
        self.links = (root_link, *ee_links)
        self.mode = mode
        self.delay = float(delay) if mode == "delay" else 0.0
        self.stale_timeout = float(stale_timeout)
        self.frame_dt = float(frame_dt)
        self.num_frames = windows.frames_for_delay(self.delay) if mode == "delay" else 1
        span = self.delay + 2.0 * self.frame_dt + 0.5
        self._tracks = {name: _LinkTrack(span) for name in self.links}
        self.received = 0
        self.rejected = 0

    def add(self, link: str, t: float, pos: np.ndarray, quat_wxyz: np.ndarray) -> bool:
        """One pose sample of one link; False (and counted) when unknown, non-finite or out of order."""
        pos = np.asarray(pos, dtype=np.float64)
        q = np.asarray(quat_wxyz, dtype=np.float64)
        n = float(np.linalg.norm(q)) if q.shape == (4,) else 0.0
        ok = (
            link in self._tracks
            and pos.shape == (3,)
            and np.all(np.isfinite(pos))
            and np.isfinite(n)
            and abs(n - 1.0) < 0.1  # a real unit quaternion, not zeros or a typo
            and self._tracks[link].add(float(t), pos, q / max(n, 1e-12))
        )
        if ok:
            self.received += 1
        else:
            self.rejected += 1
        return bool(ok)

    # --------------------------------------------------------------- state
    def complete(self) -> bool:
        return all(tr.t for tr in self._tracks.values())

    def newest_time(self) -> float | None:
        """Time up to which every link is known (the oldest of the links' newest samples)."""
        return min(tr.t[-1] for tr in self._tracks.values()) if self.complete() else None

    def first_time(self) -> float | None:
        """Earliest time at which every link is known."""
        return max(tr.t[0] for tr in self._tracks.values()) if self.complete() else None

    def state(self, now: float) -> str:
        """WAITING (not every link seen / buffer filling), LIVE, or STALE (input stopped)."""
        newest = self.newest_time()
        if newest is None:
            return "WAITING"
        if self.stale_timeout > 0 and now - newest > self.stale_timeout:
            return "STALE"
        if self.mode == "delay" and newest - self.delay < self.first_time() - 1e-9:
            return "WAITING"  # less than ``delay`` of input buffered yet
        return "LIVE"

    # -------------------------------------------------------------- window
    def window(self, now: float) -> EeWindow | None:
        """The window to publish at node time ``now``, or None (nothing to say yet / any more)."""
        if self.state(now) != "LIVE":
            return None
        newest = self.newest_time()
        if self.mode == "hold":
            t0 = newest
            times = np.array([t0])
        else:
            # Behind the newest input, not behind ``now``: every frame of the window is then
            # known input (no clamping when the input is a few ms old), and the published
            # current frame moves forward exactly as the input does.
            t0 = newest - self.delay
            times = t0 + self.frame_dt * np.arange(self.num_frames)
        poses = [self._tracks[name].sample(times) for name in self.links]
        pos = np.stack([p for p, _ in poses], axis=1)  # (K, 6, 3)
        quat = np.stack([q for _, q in poses], axis=1)  # (K, 6, 4)
        ee_pos, ee_quat = to_root_frame(pos[:, 0], quat[:, 0], pos[:, 1:], quat[:, 1:])
        lin, ang = self._tracks[self.links[0]].velocity(times, 1.0 / windows.STREAM_FPS)
        return EeWindow(
            sample_time=float(t0),
            ee_pos=ee_pos,
            ee_quat=ee_quat,
            root_quat=quat[:, 0],
            root_lin_vel=lin,
            root_ang_vel=ang,
        )
