"""The policy observation at deployment, computed by the training code's functions.

Only :mod:`m3imic_core.observations` and :mod:`m3imic_core.layout` compute
anything here — the same functions the training environment and its motion
library call on batches — so the policy sees at deployment exactly what it
saw in training. This module only moves data between the node's NumPy
arrays and batch-of-one float32 tensors (training's dtype).
"""

from __future__ import annotations

import numpy as np
import torch

from m3imic_controller.state_inputs import RobotState
from m3imic_core import layout, robot
from m3imic_core import observations as obs
from m3imic_ros.references import ReferenceWindow

DTYPE = torch.float32
_DEFAULT = robot.DEFAULT_JOINT_POS  # the artifact's default pose equals it (validated on load)


def _t(a: np.ndarray) -> torch.Tensor:
    return torch.from_numpy(np.ascontiguousarray(a, dtype=np.float32))


def modality_window(ref: ReferenceWindow) -> torch.Tensor:
    """(1, D_modality) flattened window, as ``MotionLibrary.windows`` builds it in training."""
    if ref.modality == "robot":
        w = obs.robot_window(_t(ref.joint_pos)[None])
    elif ref.modality == "human":
        w = obs.human_window(_t(ref.pose_body)[None])
    elif ref.modality == "ee":
        w = obs.ee_window(_t(ref.ee_pos)[None], _t(ref.ee_quat)[None])
    else:
        raise ValueError(f"unknown modality {ref.modality!r}")
    expected = layout.WINDOW_DIMS[ref.modality]
    if w.shape != (1, expected):
        raise ValueError(
            f"{ref.modality} window has shape {tuple(w.shape)}, expected (1, {expected})"
        )
    return w


def proprioception(
    state: RobotState, ref_root_quat: np.ndarray, last_action: np.ndarray
) -> torch.Tensor:
    """(1, 96) actor proprioception: anchor orientation error (robot IMU vs reference
    root of the current frame), body angular velocity, q - q_default, dq, last action."""
    return obs.proprioception(
        _t(state.root_quat)[None],
        _t(ref_root_quat)[None],
        _t(state.ang_vel)[None],
        _t(state.joint_pos - _DEFAULT)[None],
        _t(state.joint_vel)[None],
        _t(last_action)[None],
    )


class _Traced:
    """The m3imic_core.observations functions recorded with ``torch.jit.trace``.

    Tracing records the very operations those functions execute (same
    kernels, same order, same results — a unit test checks equality with
    the eager calls) and drops the Python dispatch of ~80 tiny tensor ops
    per tick, which dominates the cost at batch one.
    """

    def __init__(self) -> None:
        q = torch.tensor([[1.0, 0.0, 0.0, 0.0]])
        v3, j = torch.zeros(1, 3), torch.zeros(1, robot.NUM_JOINTS)
        with torch.no_grad():
            self.proprioception = torch.jit.trace(obs.proprioception, (q, q, v3, j, j, j))
            aa = torch.full((1, layout.HORIZON, layout.NUM_SMPLX_JOINTS, 3), 0.1)
            self.human_window = torch.jit.trace(obs.human_window, (aa,))
            k = len(robot.END_EFFECTOR_BODIES)
            pos = torch.zeros(1, layout.HORIZON, k, 3)
            quat = torch.tensor([1.0, 0.0, 0.0, 0.0]).repeat(1, layout.HORIZON, k, 1)
            self.ee_window = torch.jit.trace(obs.ee_window, (pos, quat))
        self.robot_window = obs.robot_window  # a reshape: nothing to gain


class ObservationBuilder:
    """Windows (cached per reference message) and proprioception for the policy.

    ``traced=True`` runs traced recordings of the m3imic_core functions
    (identical numbers, a fraction of the Python overhead); ``False`` calls
    them eagerly. ``numpy_proprioception`` (the default) computes the
    per-tick proprioception with m3imic_core's NumPy twin
    (``observations.proprioception_numpy``: the same terms, equal to float32
    rounding; 0.26 against 0.60 ms p50 per 50 Hz tick here, bench/bench_tick_stages.py); windows, computed once per
    reference, always come from the torch functions.
    """

    def __init__(
        self,
        traced: bool = True,
        numpy_proprioception: bool = True,
        reference_root_motion: bool = False,
        anchor_position_error: bool = False,
    ) -> None:
        self._cache: dict[str, tuple[ReferenceWindow, torch.Tensor]] = {}
        #: append the reference root motion to the proprioception (the artifact's layout says)
        self.reference_root_motion = bool(reference_root_motion)
        #: append the anchor position error after it (the artifact's layout says)
        self.anchor_position_error = bool(anchor_position_error)
        self._motion_cache: tuple[ReferenceWindow, np.ndarray] | None = None
        self._f = _Traced() if traced else obs
        self.numpy_proprioception = numpy_proprioception
        # The proprioception's six inputs as (1, n) float32 arrays written in place every tick, and
        # torch views of the same memory made once: no per-tick conversion copies or tensor objects.
        # Writing float64 into them rounds exactly as ``astype(np.float32)`` does, so the numbers are
        # those of a fresh conversion (a test compares with the training call); the output of the
        # functions is a new tensor (``torch.cat``), never a view of these buffers.
        nj = robot.NUM_JOINTS
        self._buf = [np.zeros((1, n), dtype=np.float32) for n in (4, 4, 3, nj, nj, nj)]
        self._buf_t = tuple(torch.from_numpy(b) for b in self._buf)

    def window(self, ref: ReferenceWindow) -> torch.Tensor:
        """(1, D_modality); computed once per reference (the node does it on arrival)."""
        hit = self._cache.get(ref.modality)
        if hit is not None and hit[0] is ref:
            return hit[1]
        f = self._f
        with torch.no_grad():
            if ref.modality == "robot":
                w = f.robot_window(_t(ref.joint_pos)[None])
            elif ref.modality == "human":
                w = f.human_window(_t(ref.pose_body)[None])
            else:
                w = f.ee_window(_t(ref.ee_pos)[None], _t(ref.ee_quat)[None])
        self._cache[ref.modality] = (ref, w)
        return w

    def proprioception(
        self, state: RobotState, ref_root_quat: np.ndarray, last_action: np.ndarray
    ) -> torch.Tensor:
        """(1, 96) float32, a new tensor each call (never a view of a buffer the next call rewrites)."""
        if self.numpy_proprioception:
            out = np.empty((1, layout.PROPRIOCEPTION_DIM), dtype=np.float32)
            obs.proprioception_numpy(
                state.root_quat,
                ref_root_quat,
                state.ang_vel,
                state.joint_pos - _DEFAULT,
                state.joint_vel,
                last_action,
                out[0],
            )
            return torch.from_numpy(out)
        q, q_ref, gyro, jpos, jvel, act = self._buf
        np.copyto(q[0], state.root_quat)
        np.copyto(q_ref[0], ref_root_quat)
        np.copyto(gyro[0], state.ang_vel)
        np.subtract(
            state.joint_pos, _DEFAULT, out=jpos[0]
        )  # in float64, then rounded once, as before
        np.copyto(jvel[0], state.joint_vel)
        np.copyto(act[0], last_action)
        with torch.no_grad():
            return self._f.proprioception(*self._buf_t)

    def root_motion(self, ref: ReferenceWindow) -> np.ndarray:
        """(40,) the reference root motion of a window (``observations.root_motion_window_numpy``,
        as training builds it from its clips), once per reference; zeros where the message carried no
        velocity."""
        hit = self._motion_cache
        if hit is None or hit[0] is not ref:
            n = ref.root_quat.shape[0]
            lin = ref.root_lin_vel if ref.root_lin_vel is not None else np.zeros((n, 3))
            ang = ref.root_ang_vel if ref.root_ang_vel is not None else np.zeros((n, 3))
            hit = self._motion_cache = (
                ref,
                obs.root_motion_window_numpy(ref.root_quat, lin, ang),
            )
        return hit[1]

    def actor_proprioception(
        self,
        state: RobotState,
        ref: ReferenceWindow,
        last_action: np.ndarray,
        anchor_error: np.ndarray | None = None,
    ) -> torch.Tensor:
        """(1, 96): the actor's ``proprio``; + 40 with the reference root motion, + 3 with the anchor
        position error (``anchor_error``, (3,) m in the robot pelvis frame, which the option needs)."""
        p = self.proprioception(state, ref.root_quat[0], last_action)
        parts = [p]
        if self.reference_root_motion:
            parts.append(_t(self.root_motion(ref))[None])
        if self.anchor_position_error:
            if anchor_error is None:
                raise ValueError("the policy takes the anchor position error and none was given")
            parts.append(_t(anchor_error)[None])
        return parts[0] if len(parts) == 1 else torch.cat(parts, dim=-1)

    def build(
        self,
        state: RobotState,
        ref: ReferenceWindow,
        last_action: np.ndarray,
        anchor_error: np.ndarray | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """(window (1, D), proprio (1, 96 / 136 / 139)) for the policy's ``forward``."""
        return self.window(ref), self.actor_proprioception(state, ref, last_action, anchor_error)
