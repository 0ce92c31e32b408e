"""Safety checks that need the robot's kinematics: falls and far references.

A deployed robot has no height sensor; the pelvis height is estimated from
what the policy node has — IMU orientation and joint angles — by forward
kinematics of the G1 model with the lowest foot on the ground (the same
m3imic_core scene the simulator and training use; meshes stripped, one
``mj_kinematics`` costs a few microseconds). Tilt is the angle between the
pelvis z axis and world up, from the IMU alone.

Before tracking starts, the reference's current frame is compared with the
robot: root orientation (all modalities), joint angles (robot modality) and
end-effector positions in the pelvis frame (ee modality). A reference too
far away is refused — tracking it would make the policy snap.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from m3imic_controller.state_inputs import RobotState
from m3imic_core import robot, scene
from m3imic_ros.references import ReferenceWindow


def _world_z_row(q: np.ndarray) -> np.ndarray:
    """Third row of R(q) (wxyz): world z of a body-frame vector is this · v."""
    w, x, y, z = np.asarray(q, dtype=np.float64).tolist()
    return np.array([2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y)])


def _tilt(z_row: np.ndarray) -> float:
    return float(math.acos(max(-1.0, min(1.0, float(z_row[2])))))


def tilt_angle(root_quat: np.ndarray) -> float:
    """Angle (rad) between the pelvis z axis and world up."""
    return _tilt(_world_z_row(root_quat))


def orientation_error(a: np.ndarray, b: np.ndarray) -> float:
    """Rotation angle (rad) between two wxyz orientations."""
    d = abs(float(np.dot(a, b)))
    return 2.0 * math.acos(min(1.0, d))


class RobotKinematics:
    """Pelvis-frame forward kinematics of the G1 (no floor, no meshes)."""

    def __init__(self) -> None:
        self.model = scene.load_model(floor=False, visual_meshes=False)
        self.data = mujoco.MjData(self.model)
        idx = scene.SceneIndex(self.model)
        self._qadr = idx.qpos_adr
        body = lambda n: mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, n)  # noqa: E731
        self._feet = np.array([body(b) for b in robot.FOOT_BODIES])
        self._ee = np.array([body(b) for b in robot.END_EFFECTOR_BODIES])
        geom = lambda n: mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_GEOM, n)  # noqa: E731
        self._soles = np.array([geom(f"{side}_foot4_collision") for side in ("left", "right")])
        self._root_adr = 0  # the free joint of the pelvis comes first in g1.xml
        self._default_clearance = self._foot_clearance(robot.DEFAULT_JOINT_POS)

    def _fk(self, q: np.ndarray) -> None:
        qpos = self.data.qpos
        qpos[:] = 0.0
        qpos[3] = 1.0  # pelvis at the origin, identity: results are in the pelvis frame
        qpos[self._qadr] = q
        mujoco.mj_kinematics(self.model, self.data)

    def _foot_clearance(self, q: np.ndarray) -> float:
        self._fk(q)
        return float(-self.data.xpos[self._feet, 2].min())

    def pelvis_height(self, state: RobotState, z_row: np.ndarray | None = None) -> float:
        """Estimated pelvis height (m) above the lowest foot sole, lowest foot on the floor.

        Calibrated so that the default pose on a flat floor gives
        ``robot.DEFAULT_ROOT_HEIGHT``. ``z_row``: ``_world_z_row(state.root_quat)`` if the caller has it.
        """
        self._fk(state.joint_pos)
        if z_row is None:
            z_row = _world_z_row(state.root_quat)
        clearance = float(-(self.data.xpos[self._feet] @ z_row).min())
        return clearance + (robot.DEFAULT_ROOT_HEIGHT - self._default_clearance)

    def sole_points(self, q: np.ndarray) -> np.ndarray:
        """(4, 3) the two ends (toe, heel) of each foot's sole, left foot first, in the pelvis frame:
        the ends of the middle sole capsule, one radius below its axis."""
        self._fk(q)
        c = self.data.geom_xpos[self._soles]  # (2, 3)
        mat = self.data.geom_xmat[self._soles].reshape(-1, 3, 3)
        axis, down = mat[:, :, 2], -mat[:, :, 0]  # capsule axis (local z), the foot's down
        half, radius = self.model.geom_size[self._soles, 1], self.model.geom_size[self._soles, 0]
        ends = [c + s * half[:, None] * axis + radius[:, None] * down for s in (-1.0, 1.0)]
        return np.stack(ends, axis=1).reshape(4, 3)

    def end_effectors(self, q: np.ndarray) -> np.ndarray:
        """(5, 3) positions of ``robot.END_EFFECTOR_BODIES`` in the pelvis frame."""
        self._fk(q)
        return self.data.xpos[self._ee].copy()

    def end_effector_poses(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(5, 3) positions and (5, 4) wxyz orientations in the pelvis frame (the ee modality's frame)."""
        self._fk(q)
        return self.data.xpos[self._ee].copy(), self.data.xquat[self._ee].copy()


@dataclass(frozen=True)
class SafetyLimits:
    fall_max_tilt: float = 1.0  # rad; 0 disables
    fall_min_height: float = 0.3  # m; 0 disables
    start_max_orientation_error: float = 0.8  # rad, reference root vs IMU
    start_max_joint_error: float = 0.6  # rad, robot modality
    start_max_ee_error: float = 0.3  # m, ee modality


class SafetyMonitor:
    def __init__(
        self, limits: SafetyLimits = SafetyLimits(), kinematics: RobotKinematics | None = None
    ):
        self.limits = limits
        self.kin = kinematics or RobotKinematics()

    def fall(self, state: RobotState) -> str:
        """Why the robot counts as fallen, or '' when it does not."""
        lim = self.limits
        z_row = _world_z_row(state.root_quat)  # once for both checks
        if lim.fall_max_tilt > 0:
            t = _tilt(z_row)
            if t > lim.fall_max_tilt:
                return f"pelvis tilted {t:.2f} rad (limit {lim.fall_max_tilt})"
        if lim.fall_min_height > 0:
            h = self.kin.pelvis_height(state, z_row)
            if h < lim.fall_min_height:
                return f"estimated pelvis height {h:.2f} m (limit {lim.fall_min_height})"
        return ""

    def too_far(self, state: RobotState, ref: ReferenceWindow) -> str:
        """Why ``ref`` is too far from the robot to start tracking, or ''."""
        lim = self.limits
        e = orientation_error(state.root_quat, ref.root_quat[0])
        if e > lim.start_max_orientation_error:
            return (
                f"root orientation differs by {e:.2f} rad (max {lim.start_max_orientation_error})"
            )
        if ref.joint_pos is not None:
            d = np.abs(ref.joint_pos[0] - state.joint_pos)
            j = int(np.argmax(d))
            if d[j] > lim.start_max_joint_error:
                return (
                    f"{robot.JOINT_NAMES[j]} differs by {d[j]:.2f} rad (reference {ref.joint_pos[0, j]:.2f}, "
                    f"robot {state.joint_pos[j]:.2f}; max {lim.start_max_joint_error})"
                )
        if ref.ee_pos is not None:
            d = np.linalg.norm(ref.ee_pos[0] - self.kin.end_effectors(state.joint_pos), axis=-1)
            k = int(np.argmax(d))
            if d[k] > lim.start_max_ee_error:
                return f"{robot.END_EFFECTOR_BODIES[k]} is {d[k]:.2f} m from the robot's (max {lim.start_max_ee_error})"
        return ""
