"""Batched physics: N G1 instances stepped together, physics outside Python.

This is the seam between the simulator and everything else. The environment
only sees :class:`PhysicsBackend` — batched ``qpos``/``qvel``/``sensordata``
torch tensors on the backend's ``device``, ``set_state``, ``add_velocity``
and ``step(ctrl)`` — so the backends below are interchangeable without
touching observations, rewards or terminations:

* :class:`MujocoRolloutBackend` (``rollout``): ``mujoco.rollout``'s C++
  thread pool on the CPU; one call advances every instance by
  ``decimation`` physics steps with the control held (zero-order hold, as a
  motor driver receives a 50 Hz command). Its tensors are float64 views of
  the rollout's own NumPy buffers (no copies).
* :class:`MujocoWarpBackend` (``warp``): MuJoCo Warp (``mujoco-warp``) on a
  CUDA device or on warp's CPU device; its tensors are float32 views of the
  warp arrays (``wp.to_torch``, zero-copy), so on a GPU the state never
  leaves the device.

The PD law lives in the scene's affine actuators (``m3imic_core.scene``),
exactly as the sim node applies it, and both backends draw the same
per-instance randomisation from the same seed (:func:`draw_randomization`).

After every call the position- and velocity-stage sensors (body poses and velocities, the IMU
orientation and gyro) describe the state in ``qpos``/``qvel``, as the sim node's readouts do
(``Simulator.refresh``): MuJoCo computes sensors at the start of ``mj_step``, so those a step
leaves behind are one physics step (5 ms) older than its state, and the policy would see its
IMU lag its joints in training only. A kinematics pass refreshes them (a third of the cost of
a forward pass); the acceleration-stage ones (contact forces, accelerometer: rewards only)
need the constraint solve and stay those of the last physics step's start.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import Protocol

import mujoco
import mujoco.rollout
import numpy as np
import torch

from m3imic_core import robot, scene

BACKENDS = ("rollout", "warp")


class PhysicsBackend(Protocol):
    num_envs: int
    device: torch.device  # where qpos/qvel/sensordata live and where inputs are expected
    model: mujoco.MjModel  # nominal model (addresses, sizes)
    index: scene.SceneIndex
    qpos: torch.Tensor  # (N, nq)
    qvel: torch.Tensor  # (N, nv)
    sensordata: torch.Tensor  # (N, nsensordata)

    def set_state(self, env_ids: torch.Tensor, qpos: torch.Tensor, qvel: torch.Tensor) -> None: ...

    def add_velocity(self, env_ids: torch.Tensor, dqvel: torch.Tensor) -> None: ...

    def step(self, ctrl: torch.Tensor) -> None: ...

    def close(self) -> None: ...


@dataclass
class Randomization:
    """Per-instance model randomisation (the method's ranges); all off = nominal."""

    friction: tuple[float, float] | None = (0.1, 1.6)  # foot/floor sliding friction
    mass_scale: tuple[float, float] | None = (0.8, 1.2)  # every body mass x U(a, b)
    torso_com: float | None = 0.1  # m, +/- per axis on torso_link CoM

    @classmethod
    def off(cls) -> Randomization:
        return cls(friction=None, mass_scale=None, torso_com=None)


def draw_randomization(
    base: mujoco.MjModel, n: int, rnd: Randomization, rng: np.random.Generator
) -> dict[str, np.ndarray]:
    """The randomised model fields of ``n`` instances, ``(n, ...)`` each, keyed by ``MjModel`` name.

    Only the fields ``rnd`` randomises are returned. The draws are made instance by instance in a
    fixed order, so one seed gives every backend the same robots.
    """
    floor = mujoco.mj_name2id(base, mujoco.mjtObj.mjOBJ_GEOM, "floor")
    torso = mujoco.mj_name2id(base, mujoco.mjtObj.mjOBJ_BODY, "torso_link")
    feet = [i for i in range(base.ngeom) if scene.FOOT_GEOM.match(base.geom(i).name or "")]
    out: dict[str, np.ndarray] = {}
    if rnd.friction is not None:
        out["geom_friction"] = np.repeat(base.geom_friction[None], n, 0)
    if rnd.mass_scale is not None:
        out["body_mass"] = np.repeat(base.body_mass[None], n, 0)
        out["body_inertia"] = np.repeat(base.body_inertia[None], n, 0)
    if rnd.torso_com is not None and torso >= 0:
        out["body_ipos"] = np.repeat(base.body_ipos[None], n, 0)
    for k in range(n):
        if rnd.friction is not None:
            mu = rng.uniform(*rnd.friction)
            out["geom_friction"][k, feet, 0] = mu
            if floor >= 0:
                out["geom_friction"][k, floor, 0] = mu
        if rnd.mass_scale is not None:
            s = rng.uniform(*rnd.mass_scale, size=base.nbody)
            s[0] = 1.0
            out["body_mass"][k] = base.body_mass * s
            out["body_inertia"][k] = base.body_inertia * s[:, None]
        if "body_ipos" in out:
            out["body_ipos"][k, torso] = base.body_ipos[torso] + rng.uniform(
                -rnd.torso_com, rnd.torso_com, 3
            )
    return out


def randomized_models(
    base: mujoco.MjModel, n: int, rnd: Randomization, rng: np.random.Generator
) -> list[mujoco.MjModel]:
    """``n`` copies of ``base`` with friction / masses / CoM drawn from ``rnd``."""
    fields = draw_randomization(base, n, rnd, rng)
    models = []
    for k in range(n):
        m = copy.copy(base)
        for name, values in fields.items():
            getattr(m, name)[:] = values[k]
        models.append(m)
    return models


def make_backend(
    name: str,
    num_envs: int,
    device: str = "cpu",
    nthread: int = 2,
    randomization: Randomization | None = None,
    seed: int = 0,
) -> PhysicsBackend:
    """The backend ``name`` (:data:`BACKENDS`); ``device`` is where ``warp`` runs (``rollout``: CPU)."""
    if name == "rollout":
        return MujocoRolloutBackend(
            num_envs, nthread=nthread, randomization=randomization, seed=seed
        )
    if name == "warp":
        return MujocoWarpBackend(num_envs, device=device, randomization=randomization, seed=seed)
    raise ValueError(f"env.physics_backend {name!r}: choose one of {', '.join(BACKENDS)}")


def _host(x, dtype=None) -> np.ndarray:
    """A CPU tensor or array-like as a NumPy array (a view where it can be)."""
    a = x.detach().cpu().numpy() if torch.is_tensor(x) else np.asarray(x)
    return a if dtype is None else a.astype(dtype, copy=False)


def wp_to_numpy(wp, array) -> np.ndarray:
    return wp.to_torch(array).cpu().numpy()


def kinematic_sensor_columns(m: mujoco.MjModel) -> np.ndarray:
    """The ``sensordata`` columns of the position- and velocity-stage sensors."""
    stages = (int(mujoco.mjtStage.mjSTAGE_POS), int(mujoco.mjtStage.mjSTAGE_VEL))
    cols = [
        np.arange(m.sensor_adr[i], m.sensor_adr[i] + m.sensor_dim[i])
        for i in range(m.nsensor)
        if int(m.sensor_needstage[i]) in stages
    ]
    return np.concatenate(cols) if cols else np.zeros(0, dtype=int)


def _default_state(m: mujoco.MjModel) -> mujoco.MjData:
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key("default").id)
    mujoco.mj_forward(m, d)
    return d


class MujocoRolloutBackend:
    """CPU backend on ``mujoco.rollout`` with ``nthread`` worker threads."""

    def __init__(
        self,
        num_envs: int,
        nthread: int = 2,
        randomization: Randomization | None = None,
        seed: int = 0,
        decimation: int = robot.DECIMATION,
    ):
        self.num_envs = num_envs
        self.device = torch.device("cpu")
        self.decimation = decimation
        self.model = scene.load_model(visual_meshes=False)
        self.index = scene.SceneIndex(self.model)
        self.rng = np.random.default_rng(seed)
        rnd = randomization or Randomization.off()
        self.models = randomized_models(self.model, num_envs, rnd, self.rng)
        self.nthread = max(1, nthread)
        self._datas = [mujoco.MjData(self.model) for _ in range(self.nthread)]
        self._rollout = mujoco.rollout.Rollout(nthread=self.nthread)
        self._spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
        self.nstate = mujoco.mj_stateSize(self.model, self._spec)
        m = self.model
        # FULLPHYSICS layout: time | qpos | qvel | act | history | plugin
        self._qpos_sl = slice(1, 1 + m.nq)
        self._qvel_sl = slice(1 + m.nq, 1 + m.nq + m.nv)
        d = _default_state(m)
        s0 = np.empty(self.nstate)
        mujoco.mj_getState(m, d, s0, self._spec)
        self.state = np.tile(s0, (num_envs, 1))
        self._sens = np.tile(d.sensordata.copy(), (num_envs, 1))
        # torch views of the NumPy buffers rollout writes into (updated in place, never copied)
        state_t = torch.from_numpy(self.state)
        self.qpos = state_t[:, self._qpos_sl]
        self.qvel = state_t[:, self._qvel_sl]
        self.sensordata = torch.from_numpy(self._sens)
        self._state_out = np.empty((num_envs, decimation, self.nstate))
        self._sens_out = np.empty((num_envs, decimation, m.nsensordata))
        self._ctrl = np.empty((num_envs, decimation, m.nu))
        self._kin_sensors = kinematic_sensor_columns(m)
        self._checked = False
        self._fk_data = mujoco.MjData(m)

    def set_state(self, env_ids, qpos, qvel) -> None:
        """Teleport instances ``env_ids`` and refresh their sensors (no time passes)."""
        ids = np.atleast_1d(_host(env_ids))
        self.state[ids, self._qpos_sl] = _host(qpos, np.float64)
        self.state[ids, self._qvel_sl] = _host(qvel, np.float64)
        d = self._fk_data
        for e in ids:
            m = self.models[e]
            mujoco.mj_setState(m, d, self.state[e], self._spec)
            d.ctrl[:] = d.qpos[self.index.qpos_adr]
            mujoco.mj_forward(m, d)
            self._sens[e] = d.sensordata

    def _refresh_kinematic_sensors(self, ids) -> None:
        """Position- and velocity-stage sensors of instances ``ids`` for their current state."""
        d, cols = self._fk_data, self._kin_sensors
        for e in ids:
            m = self.models[e]
            mujoco.mj_setState(m, d, self.state[e], self._spec)
            mujoco.mj_kinematics(m, d)
            mujoco.mj_comPos(m, d)
            mujoco.mj_sensorPos(m, d)
            mujoco.mj_comVel(m, d)
            # explicitly: mj_sensorVel reuses subtree velocities it finds flagged in the data,
            # which are the previous instance's here
            mujoco.mj_subtreeVel(m, d)
            mujoco.mj_sensorVel(m, d)
            self._sens[e, cols] = d.sensordata[cols]

    def add_velocity(self, env_ids, dqvel) -> None:
        """Add a velocity change (e.g. a push) to instances ``env_ids``; their sensors see it."""
        ids = np.atleast_1d(_host(env_ids))
        self.state[ids, self._qvel_sl] += _host(dqvel, np.float64)
        self._refresh_kinematic_sensors(ids)

    def step(self, ctrl) -> None:
        """Advance all instances ``decimation`` physics steps holding ``ctrl`` (N, nu)."""
        self._ctrl[:] = _host(ctrl, np.float64)[:, None, :]
        self._rollout.rollout(
            self.models,
            self._datas,
            self.state,
            self._ctrl,
            nstep=self.decimation,
            state=self._state_out,
            sensordata=self._sens_out,
            skip_checks=self._checked,
        )
        self._checked = True
        self.state[:] = self._state_out[:, -1]
        self._sens[:] = self._sens_out[:, -1]
        self._refresh_kinematic_sensors(range(self.num_envs))

    def close(self) -> None:
        self._rollout.close()


class PhysicsOverflowError(RuntimeError):
    """MuJoCo Warp ran out of room for contacts or constraints (results would be wrong)."""


class MujocoWarpBackend:
    """MuJoCo Warp backend: every instance a warp "world" of one batched model, on ``device``.

    ``device`` is a warp/torch device name: ``cuda``, ``cuda:<k>`` or ``cpu`` (warp's CPU
    device: the same kernels compiled for the host, used by the tests). The randomised fields
    are batched model arrays (``put_model(batch_sizes=...)``) filled with
    :func:`draw_randomization`'s values; everything else is shared. ``nconmax`` is the contact
    budget per world (pooled over worlds), ``njmax`` the constraint rows per world; running out
    raises :class:`PhysicsOverflowError` instead of silently dropping contacts. On a CUDA device
    (or with ``graph=True``) the ``decimation`` physics steps of one control step are captured
    once as a graph and replayed, so a control step is one graph launch.
    """

    def __init__(
        self,
        num_envs: int,
        device: str = "cuda",
        randomization: Randomization | None = None,
        seed: int = 0,
        decimation: int = robot.DECIMATION,
        nconmax: int = 64,
        njmax: int = 320,
        graph: bool | None = None,
    ):
        try:
            import warp as wp

            wp.config.quiet = True  # before mujoco_warp's import initialises warp
            import mujoco_warp as mjw
        except ImportError as e:
            raise ImportError(
                f"env.physics_backend 'warp' needs the mujoco-warp and warp-lang packages ({e}); "
                "pip install -r requirements/gpu.txt"
            ) from None
        self._wp, self._mjw = wp, mjw
        wp.init()
        self.num_envs = num_envs
        self.decimation = decimation
        self._wp_device = wp.get_device(str(device))
        self.device = torch.device(str(self._wp_device))  # "cuda" -> "cuda:0"
        self.model = scene.load_model(visual_meshes=False)
        self.index = scene.SceneIndex(self.model)
        self.rng = np.random.default_rng(seed)
        fields = draw_randomization(
            self.model, num_envs, randomization or Randomization.off(), self.rng
        )
        d0 = _default_state(self.model)
        with wp.ScopedDevice(self._wp_device):
            self._m = mjw.put_model(self.model, batch_sizes={k: num_envs for k in fields})
            for name, values in fields.items():
                wp.to_torch(getattr(self._m, name)).copy_(torch.from_numpy(values))
            self._d = mjw.put_data(self.model, d0, nworld=num_envs, nconmax=nconmax, njmax=njmax)
        self.nconmax, self.njmax = nconmax, njmax
        # capacity overflows only: hitting the solver's iteration limit is normal (MuJoCo stops there too)
        ot = mjw.OverflowType
        self._capacity = int(ot.ALL) & ~int(ot.ITERATIONS | ot.LS_ITERATIONS)
        self._m.opt.warn_overflow = self._capacity
        # zero-copy torch views of the warp arrays
        self.qpos = wp.to_torch(self._d.qpos)
        self.qvel = wp.to_torch(self._d.qvel)
        self.sensordata = wp.to_torch(self._d.sensordata)
        self._ctrl = wp.to_torch(self._d.ctrl)
        self._overflow = wp.to_torch(self._d.overflow)
        self._qadr = torch.as_tensor(self.index.qpos_adr, device=self.device)
        #: replay the control step as a captured graph (default: on CUDA; warp also replays on CPU)
        self._use_graph = self.device.type == "cuda" if graph is None else graph
        self._graph = None

    def model_field(self, name: str) -> np.ndarray:
        """A field of the device model as NumPy, ``(N, ...)`` for the randomised (batched) ones."""
        return wp_to_numpy(self._wp, getattr(self._m, name))

    def _stream(self):
        """Warp's own stream of the device: a blocking stream, so its work and torch's on the
        (legacy) default stream run in issue order without host syncs; a graph cannot be captured
        on the legacy stream itself. (Torch work on another stream of its own would need events.)"""
        return self._wp.ScopedDevice(self._wp_device)

    def _ids(self, env_ids) -> torch.Tensor:
        return torch.as_tensor(env_ids, dtype=torch.long, device=self.device).reshape(-1)

    def set_state(self, env_ids, qpos, qvel) -> None:
        """Teleport instances ``env_ids`` and refresh their sensors (no time passes)."""
        ids = self._ids(env_ids)
        if ids.numel() == 0:
            return
        self.qpos[ids] = torch.as_tensor(qpos, device=self.device, dtype=torch.float32)
        self.qvel[ids] = torch.as_tensor(qvel, device=self.device, dtype=torch.float32)
        self._ctrl[ids] = self.qpos[ids][:, self._qadr]
        keep = self.sensordata.clone()
        with self._stream():
            self._mjw.forward(self._m, self._d)
        # the other worlds keep their acceleration-stage sensors of the last step, as on rollout
        reset = torch.zeros(self.num_envs, dtype=torch.bool, device=self.device)
        reset[ids] = True
        self.sensordata.copy_(torch.where(reset[:, None], self.sensordata, keep))

    def _kinematic_sensors(self) -> None:
        """Position- and velocity-stage sensors of every world for its current state."""
        mjw, m, d = self._mjw, self._m, self._d
        mjw.kinematics(m, d)
        mjw.com_pos(m, d)
        mjw.sensor_pos(m, d)
        mjw.com_vel(m, d)
        mjw.sensor_vel(m, d)

    def add_velocity(self, env_ids, dqvel) -> None:
        """Add a velocity change (e.g. a push) to instances ``env_ids``; their sensors see it."""
        ids = self._ids(env_ids)
        if ids.numel() == 0:
            return
        self.qvel[ids] += torch.as_tensor(dqvel, device=self.device, dtype=torch.float32)
        with self._stream():
            self._kinematic_sensors()

    def _physics_steps(self) -> None:
        for _ in range(self.decimation):
            self._mjw.step(self._m, self._d)
        self._kinematic_sensors()  # of the state the steps left

    def step(self, ctrl) -> None:
        """Advance all instances ``decimation`` physics steps holding ``ctrl`` (N, nu)."""
        self._ctrl.copy_(torch.as_tensor(ctrl, device=self.device))
        wp = self._wp
        with self._stream():
            if not self._use_graph:
                self._physics_steps()
            elif self._graph is None:
                self._physics_steps()  # compiles and loads every kernel before capture
                with wp.ScopedCapture(device=self._wp_device) as cap:
                    self._physics_steps()
                self._graph = cap.graph  # recorded, not run: the call above made this step
            else:
                wp.capture_launch(self._graph)
        flags = self._overflow & self._capacity
        if bool(flags.any()):
            raise PhysicsOverflowError(
                f"MuJoCo Warp overflow (bitmask {int(flags.max())}, mujoco_warp.OverflowType): "
                f"raise the contact budget (nconmax {self.nconmax}) or constraint rows (njmax {self.njmax})"
            )

    def close(self) -> None:
        self._graph = None
