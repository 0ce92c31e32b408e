"""The exported policy and the joint command it turns into.

``PolicyRunner`` loads an artifact (:mod:`m3imic_core.artifact`: data only,
an optional SHA-256 pin checked first, the metadata validated — refused with
a message naming every field that differs from this robot — before a weight
is read), rebuilds the network from code, runs ``encode(window, modality)``
once per reference window and ``act(latent, proprio)`` per tick (or
``forward`` when asked: the same numbers), and composes the low-level
command: ``q* = default + scale * clip(action, +/- clip)`` clamped to the
range training clamped to (the artifact's ``target_limits``: soft or hard),
``kp``/``kd`` from the artifact's metadata. The network runs in NumPy
(:class:`m3imic_core.numpy_policy.NumpyPolicy`, about half the time of a
torch call at batch 1) after it has given the torch twin's numbers
on random inputs at load; with ``backend="torch"`` in
:class:`m3imic_core.torch_policy.TorchPolicy`. Nothing that is not finite
ever leaves here: a non-finite policy output raises
:class:`PolicyOutputError` (the controller then holds its previous action),
and every command is checked with :func:`m3imic_core.pd.validate_command`.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import torch
from threadpoolctl import threadpool_limits

from m3imic_core import artifact, layout, robot
from m3imic_core.numpy_policy import LayoutError, NumpyPolicy
from m3imic_core.torch_policy import TorchPolicy

if TYPE_CHECKING:
    from m3imic_core.onnx_policy import OnnxPolicy
from m3imic_core.pd import MAX_KD, MAX_KP, JointCommand, validate_command

MODALITY_INDEX = {m: i for i, m in enumerate(layout.MODALITIES)}
BACKENDS = ("numpy", "torch", "onnx")
#: the NumPy twin must give the torch network's actions within this (float32 rounding: measured < 1e-6)
TWIN_TOLERANCE = 1e-4


def _np(x) -> np.ndarray:
    """A torch tensor's array (shared memory, no copy), or ``x``."""
    return x.numpy() if isinstance(x, torch.Tensor) else x


def _frozen(values) -> np.ndarray:
    """A read-only float64 copy: shared by every command, so nobody may write into it."""
    a = np.array(values, dtype=np.float64)
    a.flags.writeable = False
    return a


class PolicyOutputError(RuntimeError):
    """The policy produced an unusable action (wrong shape or not finite)."""


def resolve_policy_path(policy: str) -> Path:
    """``policy`` parameter → artifact path; '' means the default shipped with m3imic_core."""
    if policy:
        return Path(policy).expanduser()
    path = artifact.default_artifact_path()
    if not path.is_file():
        raise artifact.ArtifactError(
            f"no default policy artifact at {path}: the training campaign has not shipped one yet. "
            "Pass one explicitly: `ros2 run m3imic_controller policy_node --ros-args -p policy:=/path/to/policy.safetensors` "
            "(written by `m3imic-export`)."
        )
    return path


class PolicyRunner:
    """A validated policy artifact plus the robot facts from its metadata."""

    def __init__(
        self, net: TorchPolicy, metadata: dict, source: str = "policy", use_act: bool = True
    ):
        #: the torch network (always built: the reference the NumPy twin is checked against)
        self.net = net
        # the network runs in torch unless load() has checked a NumPy twin and set it here
        self.twin: NumpyPolicy | OnnxPolicy | None = (
            None  # numpy or onnxruntime, checked against torch
        )
        self.backend = "torch"
        self.backend_note = ""
        self.metadata = metadata
        self.source = source
        #: encode once per window + act per tick; False: forward per tick (tests compare the two)
        self.use_act = bool(use_act)
        r = metadata["robot"]
        self.joint_names = tuple(r["joint_names"])
        self.default = _frozen(r["default_joint_pos"])
        self.scale = _frozen(r["action_scale"])
        self.clip = float(r["action_clip"])
        self.control_dt = float(r["control_dt"])  # s, the rate the policy was trained at
        self.kp = _frozen(r["kp"])
        self.kd = _frozen(r["kd"])
        # the range training clamped targets to (soft limits unless the artifact says otherwise)
        self.target_limits = artifact.target_limits(metadata)
        #: the policy was trained with the reference root motion in its proprioception (136 values)
        self.reference_root_motion = layout.reference_root_motion_of(metadata)
        #: ... and the anchor position error (139): the node needs odometry for it
        self.anchor_position_error = layout.anchor_position_error_of(metadata)
        self.proprio_dim = layout.proprioception_dim_of(metadata)
        lim = np.asarray(robot.TARGET_LIMITS[self.target_limits], dtype=np.float64)
        self.q_min, self.q_max = _frozen(lim[:, 0]), _frozen(lim[:, 1])
        self._zero = _frozen(np.zeros(robot.NUM_JOINTS))
        # Position commands share these read-only gain and zero arrays (no per-tick copies), validated
        # here once: per tick, ``safe`` then only has the position targets left to check.
        validate_command(JointCommand(self.default, self._zero, self._zero, self.kp, self.kd))

    @classmethod
    def load(
        cls,
        path: str | Path,
        num_threads: int = 1,
        use_act: bool = True,
        backend: str = "numpy",
        sha256: str = "",
    ) -> PolicyRunner:
        """Load and validate ``path`` (raises ``ArtifactError`` saying what is wrong).

        ``sha256`` (hex, optional) pins the file's hash. ``backend`` "numpy" (or "onnx") runs the network
        in the NumPy (onnxruntime) twin when it gives the torch network's numbers (:meth:`check_twin`),
        "torch" in torch.
        """
        if backend not in BACKENDS:
            raise ValueError(f"backend {backend!r}: one of {', '.join(BACKENDS)}")
        if num_threads > 0:
            torch.set_num_threads(num_threads)  # one thread: lowest, steadiest latency at batch 1
            # and as many for NumPy's BLAS, which runs the twin: OpenBLAS splits a matrix-vector product
            # as large as the human encoder's first layer (512 x 1260) over its worker threads, and a
            # worker at normal priority, starved by other processes, stalls a real-time tick (measured:
            # 250 missed ticks in 5 min for human only, against 0-2 for the smaller encoders)
            threadpool_limits(limits=num_threads, user_api="blas")
        weights, meta = artifact.load_weights(path, sha256_pin=sha256)
        eps = meta["network"]["normalizer_eps"]  # validated by load_weights
        dim = layout.proprioception_dim_of(meta)
        try:
            net = TorchPolicy.from_weights(weights, eps, dim)
        except LayoutError as e:
            raise artifact.ArtifactError(f"{path}: {e}") from None
        runner = cls(net, meta, str(path), use_act=use_act)
        runner.check_io()
        note = "backend torch requested"
        if backend != "torch":
            if backend == "numpy":
                twin = NumpyPolicy.from_weights(weights, eps, dim)
            else:
                from m3imic_core.onnx_policy import (
                    OnnxPolicy,  # onnxruntime only where it is asked for
                )

                twin = OnnxPolicy.from_weights(weights, eps, meta)
            diff = runner.check_twin(twin)
            if diff > TWIN_TOLERANCE:
                note = f"the {backend} twin differs from torch by {diff:.2g} (> {TWIN_TOLERANCE}); running torch"
            else:
                runner.twin, runner.backend, note = twin, backend, ""
        runner.backend_note = note
        return runner

    def check_twin(self, twin: NumpyPolicy, trials: int = 4) -> float:
        """Largest |action| difference between ``twin`` and the torch network, over random windows and
        proprioceptions of every modality (both paths: forward, and act on encode)."""
        gen = torch.Generator().manual_seed(1)
        worst = 0.0
        for m, i in MODALITY_INDEX.items():
            for _ in range(trials):
                w = torch.randn(1, layout.WINDOW_DIMS[m], generator=gen)
                p = torch.randn(1, self.proprio_dim, generator=gen)
                with torch.no_grad():
                    expected = self.net(w, p, i).numpy()
                got = twin.act(twin.encode(w.numpy(), i), p.numpy())
                if got.shape != expected.shape:
                    return float("inf")
                worst = max(worst, float(np.abs(got - expected).max()))
        return worst

    def check_io(self) -> None:
        """One dry run per modality: the network must map the real sizes to 29 finite actions."""
        for m, i in MODALITY_INDEX.items():
            w = torch.zeros(1, layout.WINDOW_DIMS[m])
            p = torch.zeros(1, self.proprio_dim)
            with torch.no_grad():
                a = self.net(w, p, i)
            if tuple(a.shape) != (1, robot.NUM_JOINTS) or not torch.isfinite(a).all():
                raise artifact.ArtifactError(
                    f"{self.source}: the network gives {tuple(a.shape)} for modality {m!r}, "
                    f"expected (1, {robot.NUM_JOINTS}) finite actions"
                )

    # ---------------------------------------------------------------- run
    def infer(self, window: torch.Tensor, proprio: torch.Tensor, modality: str) -> np.ndarray:
        """Raw (unclipped) action (29,), float64, by ``forward``; raises :class:`PolicyOutputError`."""
        if self.twin is not None:
            return self._checked(
                self.twin.forward(_np(window), _np(proprio), MODALITY_INDEX[modality])
            )
        with torch.no_grad():
            a = self.net(window, proprio, MODALITY_INDEX[modality])
        return self._checked(a)

    def encode(self, window: torch.Tensor, modality: str) -> torch.Tensor:
        """The latent of a reference window (only with :attr:`use_act`); depends on nothing else."""
        if self.twin is not None:
            return self.twin.encode(_np(window), MODALITY_INDEX[modality])
        with torch.no_grad():
            return self.net.encode(window, MODALITY_INDEX[modality])

    def act(self, latent: torch.Tensor, proprio: torch.Tensor) -> np.ndarray:
        """Raw action from a latent of :meth:`encode` — ``infer``'s numbers; raises :class:`PolicyOutputError`."""
        if self.twin is not None:
            return self._checked(self.twin.act(latent, _np(proprio)))
        with torch.no_grad():
            a = self.net.act(latent, proprio)
        return self._checked(a)

    def _checked(self, a) -> np.ndarray:
        a = (
            (a.detach().numpy() if isinstance(a, torch.Tensor) else a)
            .astype(np.float64)
            .reshape(-1)
        )
        if a.shape != (robot.NUM_JOINTS,):
            raise PolicyOutputError(f"policy returned {a.size} values, expected {robot.NUM_JOINTS}")
        if not np.all(np.isfinite(a)):
            raise PolicyOutputError(
                f"policy returned non-finite actions for {self.joint_names[int(np.flatnonzero(~np.isfinite(a))[0])]}"
            )
        return a

    # ------------------------------------------------------------ commands
    def clamp(self, q: np.ndarray) -> np.ndarray:
        """Clamp position targets into the artifact's target limits (a new array)."""
        return np.minimum(np.maximum(q, self.q_min), self.q_max)

    def target_from_action(self, action: np.ndarray) -> np.ndarray:
        """``clamp(default + scale · clip(action))``: training's action -> target map, then the target limits."""
        t = np.maximum(
            np.asarray(action, dtype=np.float64), -self.clip
        )  # np.clip without its Python wrapper
        np.minimum(t, self.clip, out=t)
        np.multiply(t, self.scale, out=t)
        np.add(t, self.default, out=t)
        np.maximum(t, self.q_min, out=t)
        return np.minimum(t, self.q_max, out=t)

    def action_from_target(self, q: np.ndarray) -> np.ndarray:
        """The (effective) action that would command ``q``: (q - default) / scale."""
        return (np.asarray(q, dtype=np.float64) - self.default) / self.scale

    def position_command(self, q: np.ndarray) -> JointCommand:
        """Nominal-gain position command to ``q`` (clamped to the target limits).

        velocity, effort, kp and kd are the runner's own read-only arrays (validated at load), shared.
        """
        return JointCommand(self.clamp(q), self._zero, self._zero, self.kp, self.kd)

    def action_command(self, action: np.ndarray) -> JointCommand:
        return JointCommand(
            self.target_from_action(action), self._zero, self._zero, self.kp, self.kd
        )

    def damping_command(self) -> JointCommand:
        """kp = 0, nominal kd, zero targets: the passive fallback."""
        return JointCommand.damping(self.kd)

    def safe(self, cmd: JointCommand) -> tuple[JointCommand, str]:
        """``cmd`` if it validates and lies in the target limits, else the damping command and why.

        One vectorised check on the fast path; :func:`validate_command` (which
        names the first bad field and joint) only runs when it fails. A command
        of this runner's (:meth:`position_command`, :meth:`action_command`)
        carries its read-only gain and zero arrays, validated at load: only the
        position targets are checked (the range test also fails for NaN).
        """
        if (
            cmd.kp is self.kp
            and cmd.kd is self.kd
            and cmd.velocity is self._zero
            and cmd.effort is self._zero
        ):
            pos = cmd.position
            if (
                np.shape(pos) == (robot.NUM_JOINTS,)
                and ((pos >= self.q_min - 1e-9) & (pos <= self.q_max + 1e-9)).all()
            ):
                return cmd, ""
        try:
            arr = np.stack([cmd.position, cmd.velocity, cmd.effort, cmd.kp, cmd.kd])
        except ValueError as e:
            return self.damping_command(), f"malformed command ({e})"
        if (
            arr.shape == (5, robot.NUM_JOINTS)
            and np.isfinite(arr).all()
            and (arr[3:] >= 0).all()
            and (arr[3] <= MAX_KP).all()
            and (arr[4] <= MAX_KD).all()
            and (np.abs(arr[2]) <= robot.EFFORT_LIMIT).all()
            and (
                not arr[3].any()
                or ((arr[0] >= self.q_min - 1e-9) & (arr[0] <= self.q_max + 1e-9)).all()
            )
        ):
            return cmd, ""
        try:
            validate_command(cmd)
        except ValueError as e:
            return self.damping_command(), str(e)
        return (
            self.damping_command(),
            f"position target outside the {self.target_limits} joint limits",
        )
