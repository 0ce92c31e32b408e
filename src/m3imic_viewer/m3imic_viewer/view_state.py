"""What the browser view shows, without ROS or a web server: poses, the reference ghost, status text.

The viewer node copies the newest message of each topic in here (plain
arrays and fields); :meth:`ViewState.frame` turns them into body poses of the
robot and of the reference ghost with MuJoCo's forward kinematics
(:class:`m3imic_core.kinematic_pose.KinematicG1`) — the same placement the
simulator computes — and :func:`status_markdown` into the panel text. Frames
are drawn at most at ``rate`` Hz on the caller's clock (:class:`FrameGate`):
whatever arrived in between is superseded (counted as dropped), so a slow
browser or a busy machine costs frames of the view, never the control loop's
time.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from m3imic_core import human_skeleton, robot
from m3imic_core import rotations as rot
from m3imic_core.kinematic_pose import KinematicG1, PoseError, qpos_from

#: the base pose arrives on its own topic; joint states older or newer than this by more are
#: still drawn (a robot without ground truth has none), with the base where it was last seen
BASE_DEFAULT = (np.array([0.0, 0.0, robot.DEFAULT_ROOT_HEIGHT]), np.array([1.0, 0.0, 0.0, 0.0]))


class FrameGate:
    """At most one frame per ``1/rate`` s of the clock the caller passes in (tests drive it)."""

    def __init__(self, rate: float) -> None:
        if not 0.1 <= rate <= 120.0:
            raise ValueError(f"rate={rate} Hz is outside [0.1, 120]")
        self.period = 1.0 / rate
        self._next = -np.inf
        self.drawn = 0
        self.dropped = 0  # updates superseded before they were drawn
        self._pending = 0

    def offer(self) -> None:
        """A new input arrived."""
        self._pending += 1

    def due(self, now: float) -> bool:
        """True when a frame should be drawn at ``now`` (and there is something new)."""
        if (
            self._pending == 0 or now < self._next - 0.1 * self.period
        ):  # (a timer fires a little early)
            return False
        self.dropped += self._pending - 1
        self._pending = 0
        self.drawn += 1
        # on schedule: the next slot; far behind (a busy machine): one period from now, no burst
        self._next = (
            self._next + self.period if now - self._next < self.period else now + self.period
        )
        return True


@dataclass
class Pose:
    body_names: list[str]
    pos: np.ndarray  # (B, 3)
    quat_wxyz: np.ndarray  # (B, 4)


@dataclass
class ViewState:
    """The newest inputs, and the robot / ghost poses they give."""

    robot_kin: KinematicG1 = field(default_factory=KinematicG1)
    ghost_kin: KinematicG1 | None = None
    base: tuple[np.ndarray, np.ndarray] = BASE_DEFAULT
    base_seen: bool = False
    joints_seen: bool = False
    reference: str = ""  # "robot" | "ee" | "human" | ""
    reference_clip_time: float | None = None
    ee: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None  # local pos, quat, root quat
    human: np.ndarray | None = None  # (22, 3) human reference's skeleton joints, pelvis at origin
    policy: dict = field(default_factory=dict)
    sim: dict = field(default_factory=dict)
    rejected: int = 0
    error_mm: float | None = None
    #: bumped by every input that moves the robot / the reference: a frame re-sends only what moved
    robot_version: int = 0
    reference_version: int = 0

    def __post_init__(self) -> None:
        if self.ghost_kin is None:
            self.ghost_kin = KinematicG1(self.robot_kin.model)

    # -------------------------------------------------------------- inputs
    def set_base(self, pos: Sequence[float], quat_wxyz: Sequence[float]) -> None:
        q = qpos_from(pos, quat_wxyz)  # validates
        self.base = (q[0:3].copy(), q[3:7].copy())
        self.base_seen = True
        self.robot_version += 1
        # the targets and the stick figure sit at the pelvis
        self.reference_version += self.reference in ("ee", "human")

    def set_joints(self, names: Sequence[str], positions: Sequence[float]) -> None:
        """A joint state (any order, any subset of the G1's joints); raises PoseError if unusable."""
        q = qpos_from(self.base[0], self.base[1], names, positions, self.robot_kin.data.qpos)
        self.robot_kin.set_qpos(q)
        self.joints_seen = True
        self.robot_version += 1

    def set_robot_reference(
        self, root_pos, root_quat_wxyz, names, positions, clip_time: float | None = None
    ) -> None:
        self.ghost_kin.set_qpos(qpos_from(root_pos, root_quat_wxyz, names, positions))
        self.reference, self.reference_clip_time, self.ee = "robot", clip_time, None
        self.reference_version += 1

    def set_ee_reference(
        self, positions, quats_wxyz, root_quat_wxyz, clip_time: float | None = None
    ) -> None:
        p = np.asarray(positions, float).reshape(-1, 3)
        q = np.asarray(quats_wxyz, float).reshape(-1, 4)
        r = np.asarray(root_quat_wxyz, float)
        if len(p) != len(q) or not (np.isfinite(p).all() and np.isfinite(q).all()):
            raise PoseError("end-effector reference: poses must be finite, one quaternion each")
        if r.shape != (4,) or not np.isfinite(r).all() or not 0.5 < np.linalg.norm(r) < 1.5:
            raise PoseError(f"root orientation {r.tolist()} (wxyz) is not a unit quaternion")
        self.ee = (p, rot.quat_normalize(q), r / np.linalg.norm(r))
        self.reference, self.reference_clip_time = "ee", clip_time
        self.reference_version += 1

    def set_human_reference(
        self, body_pose, root_quat_wxyz, clip_time: float | None = None
    ) -> None:
        """Frame 0 of a human reference: (21, 3) SMPL-X axis-angles and the root's wxyz (Z-up world);
        raises PoseError (state unchanged) if it cannot be posed."""
        try:
            self.human = human_skeleton.joint_positions(
                body_pose, root_quat_wxyz, scale=human_skeleton.SCALE_TO_G1
            )
        except human_skeleton.SkeletonError as e:
            raise PoseError(str(e)) from e
        self.reference, self.reference_clip_time, self.ee = "human", clip_time, None
        self.reference_version += 1

    # -------------------------------------------------------------- output
    def robot_pose(self) -> Pose:
        """Body poses of the robot: the joint state placed at the base pose."""
        self.robot_kin.set_qpos(np.r_[self.base[0], self.base[1], self.robot_kin.data.qpos[7:]])
        p, q = self.robot_kin.body_poses()
        return Pose(self.robot_kin.body_names, p, q)

    def ghost_pose(self) -> Pose | None:
        if self.reference != "robot":
            return None
        p, q = self.ghost_kin.body_poses()
        return Pose(self.ghost_kin.body_names, p, q)

    def ee_targets(self) -> tuple[np.ndarray, np.ndarray] | None:
        """World positions (K, 3) and wxyz (K, 4) of the end-effector targets at the robot's pelvis."""
        if self.reference != "ee" or self.ee is None:
            return None
        p, q, r = self.ee
        rr = np.broadcast_to(r, q.shape)
        return rot.quat_apply(rr, p) + self.base[0], rot.quat_mul(rr, q)

    def human_skeleton(self) -> np.ndarray | None:
        """(bones, 2, 3) world segments of the human reference's stick figure, standing at the
        robot's pelvis at the G1's size (m3imic_core.human_skeleton); None without one."""
        if self.reference != "human" or self.human is None:
            return None
        return (self.human + self.base[0])[np.asarray(human_skeleton.BONES)]

    def tracking_error_mm(self) -> float | None:
        """E_mpkpe of the robot against the robot-modality ghost (the evaluation's definition)."""
        if self.reference != "robot" or not self.joints_seen:
            self.error_mm = None
            return None
        import torch

        from m3imic_core import tracking_metrics as tm

        self.robot_pose()  # the robot placed at the current base
        bp, bq = (torch.as_tensor(a[None]) for a in self.robot_kin.tracked_body_poses())
        rp, rq = (torch.as_tensor(a[None]) for a in self.ghost_kin.tracked_body_poses())
        ref_rel, _ = tm.reanchor(rp, rq, bp, bq)
        self.error_mm = float(tm.mpkpe(bp, ref_rel)[0]) * 1000.0
        return self.error_mm


def status_markdown(state: ViewState, gate: FrameGate | None = None) -> str:
    """The panel: policy state and timing, sim state, reference, tracking error, what was dropped."""
    p, s = state.policy, state.sim
    lines = []
    if p:
        lines += [
            f"**policy** `{p.get('state', '?')}` · modality `{p.get('modality', '?')}`",
            f"tick {1000 * p.get('tick_period_mean', 0):.1f} ms mean / "
            f"{1000 * p.get('tick_period_max', 0):.1f} ms max · compute p99 "
            f"{1000 * p.get('compute_time_p99', 0):.1f} ms · missed {p.get('missed_ticks', 0)}",
            f"dropped references {p.get('dropped_references', 0)} · invalid inputs "
            f"{p.get('invalid_inputs', 0)}",
        ]
        if p.get("message"):
            lines.append(f"_{p['message']}_")
    else:
        lines.append("**policy**: no /policy/status yet")
    if s:
        lines.append(
            f"**sim** `{s.get('mode', '?')}`{' · FALLEN' if s.get('fallen') else ''} · "
            f"t = {s.get('sim_time', 0):.2f} s · RTF {s.get('real_time_factor', 0):.2f}"
        )
    ref = state.reference or "none yet"
    t = state.reference_clip_time
    lines.append(f"**reference** {ref}" + (f" · clip t = {t:.2f} s" if t is not None else ""))
    if state.error_mm is not None:
        lines.append(f"**E_mpkpe** {state.error_mm:.0f} mm (robot vs ghost)")
    if not state.base_seen:
        lines.append("_no base pose (/sim/ground_truth/odom): the robot is drawn at the origin_")
    if gate is not None:
        lines.append(
            f"view: {gate.drawn} frames drawn, {gate.dropped} updates dropped · "
            f"{state.rejected} messages rejected"
        )
    return "  \n".join(lines)


#: the followed point: above the pelvis at about the robot's mid height
FOLLOW_HEIGHT = 0.7  # m


def follow_camera(
    position: Sequence[float], look_at: Sequence[float], pelvis: Sequence[float]
) -> tuple[np.ndarray, np.ndarray]:
    """A camera moved along with the robot: the same offset from its target (so a user's orbit and
    zoom stay), the target over the pelvis at :data:`FOLLOW_HEIGHT`."""
    offset = np.asarray(position, float) - np.asarray(look_at, float)
    target = np.array([pelvis[0], pelvis[1], FOLLOW_HEIGHT], float)
    return target + offset, target
