"""The M3imic motion-tracking environment: N G1s following reference clips.

One control step (50 Hz): actions -> joint targets -> 4 physics steps in the
backend (:mod:`m3imic_train.physics`: ``mujoco.rollout`` threads on the CPU,
or MuJoCo Warp on a GPU) -> batched PyTorch on the backend's device: rewards,
terminations, curriculum bookkeeping, resets to reference states, pushes,
observations. Observations
are built with :mod:`m3imic_core.observations`, the code the policy node
runs, and returned as an rsl-rl ``TensorDict`` with the groups

* ``ref_robot`` (290), ``ref_human`` (1260), ``ref_ee`` (450): reference windows
* ``proprio`` (96): actor proprioception (with observation noise in training); 136 with
  ``reference_root_motion``, the reference root's motion over the window appended; 3 more with
  ``anchor_position_error``, the reference pelvis in the robot pelvis frame
* ``privileged`` (231): the critic's privileged state
"""

from __future__ import annotations

import numpy as np
import torch
from tensordict import TensorDict

from m3imic_core import observations as obs
from m3imic_core import robot, tracking_metrics
from m3imic_core import torch_rotations as tr
from m3imic_train import terms
from m3imic_train.curriculum import FailureCurriculum
from m3imic_train.env_config import EnvConfig
from m3imic_train.motion_library import MotionLibrary
from m3imic_train.physics import BACKENDS, PhysicsBackend, Randomization, make_backend


def _canonical(device) -> torch.device:
    """``cuda`` -> ``cuda:<current>``, so that two names of one device compare equal."""
    d = torch.device(device)
    if d.type == "cuda" and d.index is None:
        return torch.device("cuda", torch.cuda.current_device())
    return d


class M3imicEnv:
    """rsl-rl ``VecEnv``-compatible tracking environment (float32 torch on the backend's device).

    ``physics_device`` is where the ``warp`` backend runs (the learner's device in training); the
    ``rollout`` backend always runs on the CPU. Every tensor of the environment lives on
    ``self.device`` = the backend's device, and ``motions`` must have been loaded there.
    """

    def __init__(
        self,
        cfg: EnvConfig,
        motions: MotionLibrary,
        backend: PhysicsBackend | None = None,
        physics_device: str = "cpu",
    ):
        if backend is None and cfg.physics_backend not in BACKENDS:
            raise ValueError(
                f"env.physics_backend {cfg.physics_backend!r}: choose one of {', '.join(BACKENDS)}"
            )
        self.cfg = cfg
        self.motions = motions
        self.num_envs = cfg.num_envs
        self.num_actions = robot.NUM_JOINTS
        self.dt = robot.CONTROL_DT
        self.max_episode_length = int(round(cfg.episode_length_s / self.dt))
        self.backend = backend or make_backend(
            cfg.physics_backend,
            cfg.num_envs,
            device=physics_device,
            nthread=cfg.nthread,
            randomization=Randomization() if cfg.randomize else Randomization.off(),
            seed=cfg.seed,
        )
        dev = self.device = torch.device(self.backend.device)
        if _canonical(motions.device) != _canonical(dev):
            self.backend.close()
            raise ValueError(
                f"M3imicEnv: the motion library is on {motions.device}, the physics backend on {dev}: "
                "load the motions on the backend's device (MotionLibrary.from_folder(device=...))"
            )
        self.gen = torch.Generator(device=dev).manual_seed(cfg.seed)
        idx = self.backend.index
        N = self.num_envs
        f32 = dict(dtype=torch.float32, device=dev)

        def index(a) -> torch.Tensor:
            return torch.as_tensor(a, device=dev)

        self._qadr = index(idx.qpos_adr)
        self._vadr = index(idx.qvel_adr)
        self._bpos = index(idx.body_pos)
        self._bquat = index(idx.body_quat)
        self._blin = index(idx.body_linvel)
        self._bang = index(idx.body_angvel)
        self._gyro = index(np.arange(idx.gyro.start, idx.gyro.stop))
        self._contact = index(idx.contact_force)
        self.default_q = torch.as_tensor(robot.DEFAULT_JOINT_POS, **f32)
        self.action_scale = torch.as_tensor(robot.ACTION_SCALE, **f32)
        if cfg.target_limits not in robot.TARGET_LIMITS:
            raise ValueError(
                f"env.target_limits {cfg.target_limits!r}: one of {sorted(robot.TARGET_LIMITS)}"
            )
        lim = robot.TARGET_LIMITS[cfg.target_limits]
        self.target_lo, self.target_hi = (torch.as_tensor(lim[:, i], **f32) for i in (0, 1))
        self.joint_lo, self.joint_hi = (
            torch.as_tensor(robot.JOINT_LIMITS[:, i], **f32) for i in (0, 1)
        )
        self.noise_scale = obs.proprioception_noise_scale(
            reference_root_motion=cfg.reference_root_motion,
            anchor_position_error=cfg.anchor_position_error,
        ).to(dev)
        self.curriculum = FailureCurriculum(motions.num_segments, cfg.curriculum, device=dev)
        # per-env episode state
        long = dict(dtype=torch.long, device=dev)
        self.clip = torch.zeros(N, **long)
        self.segment = torch.zeros(N, **long)
        self.t = torch.zeros(N, **long)  # local reference frame
        self.episode_length_buf = torch.zeros(N, **long)
        self.action = torch.zeros(N, 29, **f32)
        self.last_action = torch.zeros(N, 29, **f32)
        self.joint_offset = torch.zeros(N, 29, **f32)
        self.next_push = torch.zeros(N, **long)
        self.ever_failed_orientation = torch.zeros(N, dtype=torch.bool, device=dev)
        self._reset(torch.arange(N, device=dev))
        self._obs = self._observations()

    # ------------------------------------------------------------ state views
    def _robot(self) -> dict[str, torch.Tensor]:
        qpos = self.backend.qpos.float()
        qvel = self.backend.qvel.float()
        sd = self.backend.sensordata.float()
        return {
            "joint_pos": qpos[:, self._qadr],
            "joint_vel": qvel[:, self._vadr],
            "body_pos": sd[:, self._bpos],
            "body_quat": sd[:, self._bquat],
            "body_lin_vel": sd[:, self._blin],
            "body_ang_vel": sd[:, self._bang],
            "gyro": sd[:, self._gyro],
            "contact_force": sd[:, self._contact],
        }

    def _reference(self) -> dict[str, torch.Tensor]:
        f = self.motions.frame_index(self.clip, self.t)
        m = self.motions
        return {
            "body_pos": m.body_pos_w[f],
            "body_quat": m.body_quat_w[f],
            "body_lin_vel": m.body_lin_vel_w[f],
            "body_ang_vel": m.body_ang_vel_w[f],
            "joint_pos": m.joint_pos[f],
        }

    def _tracking_state(self, rb: dict, ref: dict) -> terms.TrackingState:
        return terms.TrackingState(
            body_pos=rb["body_pos"],
            body_quat=rb["body_quat"],
            body_lin_vel=rb["body_lin_vel"],
            body_ang_vel=rb["body_ang_vel"],
            joint_pos=rb["joint_pos"],
            joint_vel=rb["joint_vel"],
            ref_body_pos=ref["body_pos"],
            ref_body_quat=ref["body_quat"],
            ref_body_lin_vel=ref["body_lin_vel"],
            ref_body_ang_vel=ref["body_ang_vel"],
            ref_joint_pos=ref["joint_pos"],
            action=self.action,
            last_action=self.last_action,
            contact_force=rb["contact_force"],
        ).reanchor()

    # --------------------------------------------------------------- resets
    def _uniform(self, shape, half: float) -> torch.Tensor:
        return (torch.rand(shape, generator=self.gen, device=self.device) * 2.0 - 1.0) * half

    def reset_at_segments(self, segments: torch.Tensor, from_rest: bool = False) -> TensorDict:
        """Restart every environment in the given 1 s segments (one per env); returns the observations.

        The evaluation uses this to spread its starts evenly over the clips
        instead of drawing them at random, which is what made two evaluations
        of one policy differ by more than their standard error. ``from_rest``:
        the robot starts standing still in the default pose under the
        reference's pelvis (its heading), as a robot does when a teleoperator
        or a clip starts moving — not in the reference's state.
        """
        segments = torch.as_tensor(segments, dtype=torch.long, device=self.device)
        if segments.shape != (self.num_envs,):
            raise ValueError(
                f"reset_at_segments: need {self.num_envs} segment ids, got shape {tuple(segments.shape)}"
            )
        if segments.min() < 0 or segments.max() >= self.motions.num_segments:
            raise ValueError(
                f"reset_at_segments: segment ids must lie in [0, {self.motions.num_segments})"
            )
        self._reset(torch.arange(self.num_envs, device=self.device), segments)
        if from_rest:
            self._put_at_rest()
        self._obs = self._observations()
        return self._obs

    def _put_at_rest(self) -> None:
        """Every robot in the default pose, standing still, under its reference pelvis with its heading."""
        f = self.motions.frame_index(self.clip, self.t)
        n = self.num_envs
        root_pos = self.motions.root_pos[f].clone()
        root_pos[:, 2] = robot.DEFAULT_ROOT_HEIGHT
        root_quat = tr.yaw_quat(self.motions.root_quat[f])
        q = self.default_q.expand(n, -1)
        qpos = torch.cat([root_pos, root_quat, q], -1)
        ids = torch.arange(n, device=self.device)
        self.backend.set_state(ids, qpos, torch.zeros(n, self.backend.model.nv, device=self.device))

    def _reset(self, env_ids: torch.Tensor, segments: torch.Tensor | None = None) -> None:
        """Reference-state initialisation at a curriculum-sampled (or the given) point, with noise."""
        n = env_ids.numel()
        if n == 0:
            return
        m = self.motions
        seg = self.curriculum.sample(n, self.gen) if segments is None else segments
        clip = m.seg_clip[seg]
        t = (
            m.seg_start[seg]
            + (torch.rand(n, generator=self.gen, device=self.device) * m.seg_len[seg]).long()
        )
        self.segment[env_ids], self.clip[env_ids], self.t[env_ids] = seg, clip, t
        f = m.frame_index(clip, t)
        nz = self.cfg.reset_noise
        root_pos = m.root_pos[f].clone()
        root_pos[:, :2] += self._uniform((n, 2), nz.xy)
        root_pos[:, 2] += self._uniform((n,), nz.z)
        rpy = torch.stack(
            [
                self._uniform((n,), nz.roll_pitch),
                self._uniform((n,), nz.roll_pitch),
                self._uniform((n,), nz.yaw),
            ],
            -1,
        )
        dq = tr.axis_angle_to_quat(rpy)
        root_quat = tr.quat_mul(dq, m.root_quat[f])
        q = (m.joint_pos[f] + self._uniform((n, 29), nz.joints)).clamp(self.joint_lo, self.joint_hi)
        # free-joint velocity: linear in world, angular in the body frame
        lin = m.body_lin_vel_w[f, terms.ANCHOR].clone()
        lin[:, :2] += self._uniform((n, 2), nz.lin_xy)
        lin[:, 2] += self._uniform((n,), nz.lin_z)
        ang_w = m.body_ang_vel_w[f, terms.ANCHOR] + torch.stack(
            [
                self._uniform((n,), nz.ang_roll_pitch),
                self._uniform((n,), nz.ang_roll_pitch),
                self._uniform((n,), nz.ang_yaw),
            ],
            -1,
        )
        ang_b = tr.quat_apply_inverse(root_quat, ang_w)
        qpos = torch.cat([root_pos, root_quat, q], -1)
        qvel = torch.cat([lin, ang_b, m.joint_vel[f]], -1)
        if nz.still > 0.0:  # a robot standing in the reference's pose when the motion starts
            still = torch.rand(n, generator=self.gen, device=self.device) < nz.still
            qvel[still] = 0.0
        self.backend.set_state(env_ids, qpos, qvel)
        self.episode_length_buf[env_ids] = 0
        self.action[env_ids] = 0.0
        self.last_action[env_ids] = 0.0
        self.ever_failed_orientation[env_ids] = False
        if self.cfg.randomize:
            self.joint_offset[env_ids] = self._uniform((n, 29), self.cfg.default_joint_offset)
        self.next_push[env_ids] = self._push_delay(n)

    def _push_delay(self, n: int) -> torch.Tensor:
        lo, hi = self.cfg.pushes.interval_s
        u = torch.rand(n, generator=self.gen, device=self.device)
        return ((lo + u * (hi - lo)) / self.dt).long()

    def _push(self) -> None:
        if not self.cfg.randomize:
            return
        due = torch.nonzero(self.episode_length_buf >= self.next_push).flatten()
        if due.numel() == 0:
            return
        p = self.cfg.pushes
        k = due.numel()
        dv = torch.cat(
            [
                self._uniform((k, 2), p.lin_xy),
                self._uniform((k, 1), p.lin_z),
                self._uniform((k, 2), p.ang_roll_pitch),
                self._uniform((k, 1), p.ang_yaw),
            ],
            -1,
        )
        dq = torch.zeros(k, self.backend.model.nv, device=self.device)
        dq[:, :6] = dv
        self.backend.add_velocity(due, dq)
        self.next_push[due] = self.episode_length_buf[due] + self._push_delay(k)

    # -------------------------------------------------------- observations
    def _observations(self) -> TensorDict:
        rb = self._robot()
        ref_f = self.motions.frame_index(self.clip, self.t)
        ref_root_pos, ref_root_quat = self.motions.root_pos[ref_f], self.motions.root_quat[ref_f]
        root_pos, root_quat = rb["body_pos"][:, terms.ANCHOR], rb["body_quat"][:, terms.ANCHOR]
        q_rel = rb["joint_pos"] - self.default_q
        proprio = obs.proprioception(
            root_quat, ref_root_quat, rb["gyro"], q_rel, rb["joint_vel"], self.action
        )
        w = self.motions.windows(self.clip, self.t)
        if self.cfg.reference_root_motion:
            proprio = torch.cat([proprio, w["root_motion"]], dim=-1)
        if self.cfg.anchor_position_error:
            err = obs.anchor_position_error(root_pos, root_quat, ref_root_pos)
            proprio = torch.cat([proprio, err], dim=-1)
        if self.cfg.observation_noise:
            proprio = proprio + self._uniform(proprio.shape, 1.0) * self.noise_scale
        lin_b = tr.quat_apply_inverse(root_quat, rb["body_lin_vel"][:, terms.ANCHOR])
        ang_b = tr.quat_apply_inverse(root_quat, rb["body_ang_vel"][:, terms.ANCHOR])
        priv = obs.privileged(
            root_pos,
            root_quat,
            ref_root_pos,
            ref_root_quat,
            rb["body_pos"],
            rb["body_quat"],
            lin_b,
            ang_b,
            q_rel,
            rb["joint_vel"],
            self.action,
        )
        return TensorDict(
            {
                "ref_robot": w["robot"],
                "ref_human": w["human"],
                "ref_ee": w["ee"],
                "proprio": proprio,
                "privileged": priv,
            },
            batch_size=[self.num_envs],
        )

    def get_observations(self) -> TensorDict:
        return self._obs

    # ------------------------------------------------------------------ step
    def step(self, actions: torch.Tensor) -> tuple[TensorDict, torch.Tensor, torch.Tensor, dict]:
        self.last_action = self.action
        self.action = actions.detach().float().clamp(-robot.ACTION_CLIP, robot.ACTION_CLIP)
        target = self.default_q + self.joint_offset + self.action_scale * self.action
        if self.cfg.clamp_targets:
            target = target.clamp(self.target_lo, self.target_hi)
        self.backend.step(target)
        self.episode_length_buf += 1
        self.t += 1

        rb, ref = self._robot(), self._reference()
        s = self._tracking_state(rb, ref)
        reward, parts = terms.compute_rewards(
            s, self.cfg.reward_weights, self.dt, self.cfg.reward_sigmas
        )
        fails = terms.terminations(s, self.cfg.terminations)
        failed = torch.zeros(self.num_envs, dtype=torch.bool, device=self.device)
        for v in fails.values():
            failed |= v
        clip_end = self.t >= self.motions.clip_len[self.clip] - 1
        time_out = (self.episode_length_buf >= self.max_episode_length) | clip_end
        time_out &= ~failed
        dones = failed | time_out
        # success criterion of the paper: root orientation within 45 deg all episode
        ori_err = tr.quat_error_angle(
            ref["body_quat"][:, terms.ANCHOR], rb["body_quat"][:, terms.ANCHOR]
        )
        self.last_orientation_violation = ori_err > np.deg2rad(45.0)
        self.ever_failed_orientation |= self.last_orientation_violation
        self.last_tracking_state = s  # before resets: for evaluation metrics
        #: the global reference frame this step tracked, before resets (studies that map a failure
        #: back to the data: bench/reference_feasibility.py)
        self.last_frame = self.motions.frame_index(self.clip, self.t)
        self.last_failures = (
            fails  # per termination reason, before resets (m3imic-eval counts them)
        )

        # the segment the failure happened in (t can have moved past the reset segment)
        seg_of_t = self._segment_of(self.clip, self.t)
        self.curriculum.update(self.num_envs, seg_of_t[failed])

        log = {f"Episode_Reward/{k}": v.mean() / self.dt for k, v in parts.items()}
        for k, v in fails.items():
            log[f"Episode_Termination/{k}"] = v.float().mean()
        log["Episode_Termination/time_out"] = time_out.float().mean()
        log["Metrics/mpkpe_mm"] = 1000.0 * self._mpkpe(s).mean()
        log["Metrics/success_at_done"] = (
            (~self.ever_failed_orientation[dones]).float().mean()
            if dones.any()
            else torch.tensor(float("nan"), device=self.device)
        )  # noqa: E501
        log.update({k: torch.tensor(v) for k, v in self.curriculum.stats().items()})
        log = {k: v for k, v in log.items() if not torch.isnan(torch.as_tensor(v))}

        done_ids = torch.nonzero(dones).flatten()
        self._reset(done_ids)
        self._push()
        self._obs = self._observations()
        extras = {"time_outs": time_out, "log": log}
        return self._obs, reward, dones, extras

    def _segment_of(self, clip: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        """Curriculum segment containing local frame ``t`` of ``clip``."""
        first_seg = torch.searchsorted(self.motions.seg_clip, clip)  # seg_clip is sorted by clip
        return first_seg + torch.div(t.clamp_min(0), 50, rounding_mode="floor").clamp(
            max=(self.motions.seg_clip == clip[:, None]).sum(-1) - 1
        )

    @staticmethod
    def _mpkpe(s: terms.TrackingState) -> torch.Tensor:
        """Root-relative mean per-keypoint position error (m), per env (m3imic_core.tracking_metrics)."""
        return tracking_metrics.mpkpe(s.body_pos, s.ref_body_pos_rel)

    # ------------------------------------------------------------ resume
    def state_dict(self) -> dict:
        return {"curriculum": self.curriculum.state_dict(), "rng": self.gen.get_state()}

    def load_state_dict(self, state: dict) -> None:
        self.curriculum.load_state_dict(state["curriculum"])
        self.gen.set_state(state["rng"])

    def close(self) -> None:
        if hasattr(self.backend, "close"):
            self.backend.close()


__all__ = ["M3imicEnv"]
