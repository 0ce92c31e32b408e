"""The reference motion drawn into the sim's video: a translucent G1 ghost, target frames, a caption.

ROS-free: the sim node's subscriptions (:mod:`m3imic_sim.reference_overlay`)
hand it plain arrays from the topics the policy uses. What is drawn:

* **robot modality** (``/reference/robot``, frame 0 of the window): a second
  G1 posed by forward kinematics (:class:`m3imic_core.kinematic_pose.KinematicG1`)
  at the reference root pose, appended to the renderer's scene with
  ``mjv_addGeoms`` and made translucent — the robot's intended pose over the
  robot itself, so lag and drift show at a glance;
* **end-effector modality** (``/reference/ee``): the 5 target frames (a
  sphere and three axes each), placed in the world through the *robot's*
  pelvis position and the reference's root orientation (the message gives
  them in the reference root frame);
* **human modality** (``/reference/human``): a stick-figure SMPL-X skeleton
  (:mod:`m3imic_core.human_skeleton`: a mean-adult skeleton posed by the
  message's rotations, scaled to the G1's size) standing at the *robot's*
  pelvis, turned by the reference root orientation — posture, not the
  subject's proportions (the stack has no body model);
* a **caption**: modality, clip time, policy state and the running E_mpkpe
  (robot modality: the robot's 14 tracked bodies against the ghost's, with
  ``m3imic_core.tracking_metrics``, the evaluation's definition).
"""

from __future__ import annotations

from collections.abc import Sequence

import mujoco
import numpy as np

from m3imic_core import human_skeleton, robot
from m3imic_core import rotations as rot
from m3imic_core.kinematic_pose import KinematicG1, PoseError, qpos_from

#: the ghost's colour: a light blue, translucent enough to see the robot through it
GHOST_RGBA = (0.35, 0.65, 1.0, 0.35)
TARGET_RADIUS = 0.05  # m (large enough to show through the robot's links that it tracks)
AXIS_LENGTH = 0.16  # m
AXIS_WIDTH = 0.01  # m
BONE_RADIUS = 0.025  # m
SKELETON_RGBA = (1.0, 0.55, 0.15, 0.6)


class ReferenceGhost:
    """The newest reference frame and policy state, turned into extra scene geoms and a caption."""

    def __init__(self, model: mujoco.MjModel, rgba: Sequence[float] = GHOST_RGBA) -> None:
        self.kin = KinematicG1(model)
        self.rgba = np.asarray(rgba, dtype=np.float32)
        self.opt = mujoco.MjvOption()
        self.pert = mujoco.MjvPerturb()
        self.modality = ""  # the modality of the newest reference received ('' = none yet)
        self.clip_time: float | None = None
        self.policy_state = ""
        self.policy_modality = ""
        self._ee: tuple[np.ndarray, np.ndarray, np.ndarray] | None = (
            None  # local pos, quat, root quat
        )
        self._human: np.ndarray | None = None  # (22, 3) skeleton joints, pelvis at the origin
        self._err_sum = 0.0
        self._err_n = 0
        self.last_error_mm: float | None = None
        self.rejected = 0  # references that could not pose the ghost (logged by the node)

    # ------------------------------------------------------------ inputs
    def set_robot_reference(
        self,
        root_pos: Sequence[float],
        root_quat_wxyz: Sequence[float],
        joint_names: Sequence[str],
        joint_positions: Sequence[float],
        clip_time: float | None = None,
    ) -> None:
        """Frame 0 of a robot reference; raises :class:`PoseError` (ghost unchanged) if unusable."""
        q = qpos_from(root_pos, root_quat_wxyz, joint_names, joint_positions)
        self.kin.set_qpos(q)
        self.modality, self.clip_time = "robot", clip_time
        self._ee = self._human = None

    def set_ee_reference(
        self,
        positions: np.ndarray,
        quats_wxyz: np.ndarray,
        root_quat_wxyz: Sequence[float],
        clip_time: float | None = None,
    ) -> None:
        """Frame 0 of an end-effector reference: (5, 3) positions and (5, 4) wxyz in the reference root frame."""
        p = np.asarray(positions, dtype=np.float64)
        q = np.asarray(quats_wxyz, dtype=np.float64)
        r = np.asarray(root_quat_wxyz, dtype=np.float64)
        if p.ndim != 2 or p.shape[1] != 3 or q.shape != (p.shape[0], 4):
            raise PoseError(
                f"end-effector poses of shapes {p.shape} / {q.shape}, want (K, 3) / (K, 4)"
            )
        if not (np.all(np.isfinite(p)) and np.all(np.isfinite(q)) and np.all(np.isfinite(r))):
            raise PoseError("end-effector reference has non-finite values")
        if r.shape != (4,) or not 0.5 < np.linalg.norm(r) < 1.5:
            raise PoseError(f"root orientation {r.tolist()} (wxyz) is not a unit quaternion")
        self._ee = (p, rot.quat_normalize(q), r / np.linalg.norm(r))
        self._human = None
        self.modality, self.clip_time = "ee", clip_time

    def set_human_reference(
        self,
        body_pose: np.ndarray,
        root_quat_wxyz: Sequence[float],
        clip_time: float | None = None,
    ) -> None:
        """Frame 0 of a human reference: (21, 3) SMPL-X axis-angles and the root's wxyz (Z-up world);
        raises :class:`PoseError` (ghost unchanged) if it cannot be posed."""
        try:
            self._human = human_skeleton.joint_positions(
                body_pose, root_quat_wxyz, scale=human_skeleton.SCALE_TO_G1
            )
        except human_skeleton.SkeletonError as e:
            raise PoseError(str(e)) from e
        self.modality, self.clip_time = "human", clip_time
        self._ee = None

    def set_policy_status(self, state: str, modality: str) -> None:
        self.policy_state, self.policy_modality = state, modality

    # ------------------------------------------------------------ output
    def update_error(self, robot_data: mujoco.MjData) -> float | None:
        """Running E_mpkpe (mm) of the robot against the robot-modality ghost; None without one."""
        if self.modality != "robot":
            return None
        import torch  # the evaluation's definition (torch); only on a frame with a robot ghost

        from m3imic_core import tracking_metrics as tm

        ids = self.kin.idx.tracked_body_ids  # the robot's scene has the same layout
        body_pos = torch.as_tensor(robot_data.xpos[ids][None])
        body_quat = torch.as_tensor(robot_data.xquat[ids][None])
        ref_pos, ref_quat = (torch.as_tensor(a[None]) for a in self.kin.tracked_body_poses())
        ref_rel, _ = tm.reanchor(ref_pos, ref_quat, body_pos, body_quat)
        err = float(tm.mpkpe(body_pos, ref_rel)[0]) * 1000.0
        self._err_sum += err
        self._err_n += 1
        self.last_error_mm = err
        return err

    @property
    def mean_error_mm(self) -> float | None:
        return self._err_sum / self._err_n if self._err_n else None

    def caption(self) -> str:
        """One line: modality, clip time, policy state, E_mpkpe (now / running mean)."""
        parts = [f"reference: {self.modality or 'none yet'}"]
        if self.clip_time is not None:
            parts.append(f"clip t = {self.clip_time:5.2f} s")
        if self.policy_state:
            parts.append(f"policy {self.policy_state} ({self.policy_modality})")
        if self.last_error_mm is not None:
            parts.append(
                f"E_mpkpe {self.last_error_mm:4.0f} mm (mean {self.mean_error_mm:4.0f} mm)"
            )
        return "  |  ".join(parts)

    def decorate(self, scn: mujoco.MjvScene, robot_data: mujoco.MjData) -> None:
        """Append the ghost (or the target frames) to a scene already filled with the robot; the
        robot-modality E_mpkpe of the caption is taken here, once per video frame."""
        if self.modality == "robot":
            self.update_error(robot_data)
            n0 = scn.ngeom
            mujoco.mjv_addGeoms(
                self.kin.model,
                self.kin.data,
                self.opt,
                self.pert,
                int(mujoco.mjtCatBit.mjCAT_DYNAMIC),
                scn,
            )
            for i in range(n0, scn.ngeom):
                scn.geoms[i].rgba[:] = self.rgba
                scn.geoms[i].segid = -1  # not pickable / not part of the robot's segmentation
        elif self.modality == "ee" and self._ee is not None:
            pelvis = robot_data.xpos[self.kin.idx.root_body_id]
            for pos_w, mat in self.ee_world(pelvis):
                self._add_target(scn, pos_w, mat)
        elif self.modality == "human" and self._human is not None:
            joints = self.human_world(robot_data.xpos[self.kin.idx.root_body_id])
            for parent, child in human_skeleton.BONES:
                if scn.ngeom >= scn.maxgeom:
                    return
                _add_capsule(scn, joints[parent], joints[child], BONE_RADIUS, SKELETON_RGBA)

    def human_world(self, pelvis_pos: np.ndarray) -> np.ndarray:
        """(22, 3) world positions of the human reference's skeleton joints, standing at the robot's
        pelvis; empty without a human reference."""
        if self._human is None:
            return np.empty((0, 3))
        return self._human + np.asarray(pelvis_pos, dtype=np.float64)

    def ee_world(self, pelvis_pos: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
        """(world position, 3x3 rotation) of each end-effector target, placed at the robot's pelvis."""
        if self._ee is None:
            return []
        p, q, r = self._ee
        pos_w = rot.quat_apply(np.broadcast_to(r, q.shape), p) + np.asarray(pelvis_pos)
        quat_w = rot.quat_mul(np.broadcast_to(r, q.shape), q)
        out = []
        for pw, qw in zip(pos_w, quat_w):
            mat = np.empty(9)
            mujoco.mju_quat2Mat(mat, qw)
            out.append((pw, mat.reshape(3, 3)))
        return out

    def _add_target(self, scn: mujoco.MjvScene, pos: np.ndarray, mat: np.ndarray) -> None:
        if scn.ngeom >= scn.maxgeom - 4:
            return
        _add_geom(
            scn,
            mujoco.mjtGeom.mjGEOM_SPHERE,
            [TARGET_RADIUS] * 3,
            pos,
            np.eye(3),
            [1.0, 0.85, 0.2, 0.6],
        )
        for axis in range(3):
            rgba = [0.0, 0.0, 0.0, 0.9]
            rgba[axis] = 1.0
            _add_capsule(scn, pos, pos + AXIS_LENGTH * mat[:, axis], AXIS_WIDTH, rgba)


def _add_capsule(scn, a, b, radius: float, rgba) -> None:
    """A capsule from ``a`` to ``b`` (world), outside the robot's segmentation."""
    g = scn.geoms[scn.ngeom]
    mujoco.mjv_initGeom(
        g,
        mujoco.mjtGeom.mjGEOM_CAPSULE,
        np.zeros(3),
        np.zeros(3),
        np.eye(3).ravel(),
        np.array(rgba, np.float32),
    )
    mujoco.mjv_connector(g, mujoco.mjtGeom.mjGEOM_CAPSULE, radius, np.asarray(a), np.asarray(b))
    g.segid = -1
    scn.ngeom += 1


def _add_geom(scn, kind, size, pos, mat, rgba) -> None:
    g = scn.geoms[scn.ngeom]
    mujoco.mjv_initGeom(
        g,
        kind,
        np.asarray(size, np.float64),
        np.asarray(pos, np.float64),
        np.asarray(mat, np.float64).ravel(),
        np.asarray(rgba, np.float32),
    )
    scn.ngeom += 1


def clip_time_of(frame_index: int) -> float:
    """Clip time [s] of a reference window's frame 0 (clips stream at ``robot.MOTION_FPS``)."""
    return int(frame_index) / robot.MOTION_FPS
