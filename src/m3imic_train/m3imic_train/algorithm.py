"""rsl-rl PPO plus the M3imic multi-modal autoencoder loss.

``L = L_PPO + L_ae`` with (all MSE)::

    L_ae = 0.5 rec_r + 0.1 rec_h + 0.1 rec_e + 1.0 align + 5.0 consistency
    align       = |z_r - z_h|^2 + |z_r - z_e|^2 + |z_h - z_e|^2
    consistency = 1/2 [ MSE(D_r(z_h), s_r) + MSE(D_r(z_e), s_r) ]

Because the actor and critic see ``z`` detached, the PPO and autoencoder
losses touch disjoint parameters; minimising their sum is the same as
minimising each on its own parameters. So this subclass leaves
``PPO.update`` untouched and runs the autoencoder's mini-batch updates on
the same rollout right after it, with the same epochs / mini-batch split
and its own Adam. Nothing of rsl-rl is forked.

The method minimises that sum with one optimizer, so the autoencoder learns at
PPO's adaptive rate; ``ae_lr_schedule="follow_ppo"`` (the default) keeps that:
each update the autoencoder's Adam gets PPO's current rate times
``ae_learning_rate / learning_rate``. ``"fixed"`` keeps ``ae_learning_rate``
whatever PPO does, as this project did until `loco_v9`: with PPO's rate at
its 1e-5 floor, one autoencoder update at 1e-3 moved the actor's action
distribution 2.5-6x as far (KL 0.034-0.090) as PPO's own trust-region-limited
step (KL 0.013-0.017), because the actor reads the robot encoder's latent
(``bench/update_policy_shift.py``; docs/training_log.md, `loco_v9`–`loco_v12`).

Two things keep the update cheap on a CPU without changing what is computed:

* the robot latent ``z`` is encoded once per rollout step (in :meth:`act`)
  and stored with the transition under ``LATENT_KEY``; the actor, the critic
  and every PPO epoch read it back instead of re-running the 290-input
  encoder (ten times per sample before). Exact, because the autoencoder only
  moves after the PPO epochs.
* ``ae_mixed_precision`` runs the autoencoder's forward/backward under
  bfloat16 autocast (fp32 master weights and Adam state), about 2x faster
  GEMMs on CPUs with AVX512-BF16/AMX, and only where a timing of both says
  bf16 is faster (:func:`bf16_is_fast`); PPO itself stays fp32 (its
  importance ratio is sensitive to log-prob error) unless rsl-rl's own
  ``use_mixed_precision`` is asked for.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from rsl_rl.algorithms import PPO
from rsl_rl.utils import reduce_gradients_in_buckets
from tensordict import TensorDict

from m3imic_core import robot
from m3imic_train.models import (
    LATENT_KEY,
    OBS_GROUP,
    PRIOR_KEY,
    M3imicActor,
    M3imicCritic,
    MultiModalAutoencoder,
)
from m3imic_train.update_threads import ThreadChooser, candidate_threads


@dataclass
class AutoencoderLossWeights:
    rec_robot: float = 0.5
    rec_human: float = 0.1
    rec_ee: float = 0.1
    align: float = 1.0
    consistency: float = 5.0


def autoencoder_losses(
    ae: MultiModalAutoencoder, batch: TensorDict, w: AutoencoderLossWeights
) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
    s = {m: batch[g] for m, g in OBS_GROUP.items()}
    z = {m: ae.encode(m, s[m]) for m in s}
    rec = {m: F.mse_loss(ae.decode(m, z[m]), s[m]) for m in s}
    align = (
        (z["robot"] - z["human"]).square().sum(-1).mean()
        + (z["robot"] - z["ee"]).square().sum(-1).mean()
        + (z["human"] - z["ee"]).square().sum(-1).mean()
    )
    consistency = 0.5 * (
        F.mse_loss(ae.decode("robot", z["human"]), s["robot"])
        + F.mse_loss(ae.decode("robot", z["ee"]), s["robot"])
    )
    total = (
        w.rec_robot * rec["robot"]
        + w.rec_human * rec["human"]
        + w.rec_ee * rec["ee"]
        + w.align * align
        + w.consistency * consistency
    )
    parts = {
        "ae_rec_robot": rec["robot"],
        "ae_rec_human": rec["human"],
        "ae_rec_ee": rec["ee"],
        "ae_align": align,
        "ae_consistency": consistency,
        "ae_total": total,
    }
    return total, parts


def gemm_seconds(dtype: torch.dtype, n: int = 512, reps: int = 6, clock=time.perf_counter) -> float:
    """Best time of one (n x n) @ (n x n) product in ``dtype`` on the CPU (first call discarded)."""
    a = torch.randn(n, n).to(dtype)
    b = torch.randn(n, n).to(dtype)
    a @ b
    best = float("inf")
    for _ in range(reps):
        t0 = clock()
        a @ b
        best = min(best, clock() - t0)
    return best


def bf16_is_fast(device: str, min_speedup: float = 1.2, timer=gemm_seconds) -> bool:
    """Whether bfloat16 GEMMs are faster than fp32 here, by measuring them.

    ``torch.ops.mkldnn._is_mkldnn_bf16_supported()`` says yes on CPUs that only emulate bf16
    (AVX512F without AVX512-BF16): there bf16 GEMMs ran at 34 GFLOP/s against fp32's 169 and the
    training loop at a third of its fp32 speed. So the answer is a timing of both (~20 ms).
    """
    if torch.device(device).type == "cuda":
        return torch.cuda.is_bf16_supported()
    return timer(torch.float32) / timer(torch.bfloat16) >= min_speedup


class M3imicPPO(PPO):
    """PPO whose update also trains the modality autoencoder on the rollout."""

    actor: M3imicActor
    critic: M3imicCritic

    def __init__(
        self,
        actor,
        critic,
        storage,
        ae_learning_rate: float = 1e-3,
        ae_max_grad_norm: float = 1.0,
        ae_weights: dict | None = None,
        ae_epochs: int | None = None,
        ae_mini_batches: int = 0,
        update_threads: int | str = 0,
        ae_mixed_precision: bool = False,
        ae_lr_schedule: str = "follow_ppo",
        prior_ramp_updates: int = 100,
        **kwargs,
    ):
        super().__init__(actor, critic, storage, **kwargs)
        # room for the per-step robot latent in the rollout storage (see act)
        obs = storage.observations
        obs[LATENT_KEY] = torch.zeros(
            *obs.batch_size, self._raw_actor.autoencoder.latent_dim, device=self.device
        )
        if self._raw_actor.prior_joints:  # and for the action prior (see act)
            obs[PRIOR_KEY] = torch.zeros(*obs.batch_size, robot.NUM_JOINTS, device=self.device)
        #: bfloat16 autocast for the autoencoder update (only where the CPU/GPU computes bf16 natively)
        self.ae_mixed_precision = ae_mixed_precision and bf16_is_fast(self.device)
        #: autoencoder epochs per update (None: as PPO's, the method's setting)
        self.ae_epochs = ae_epochs or self.num_learning_epochs
        #: autoencoder mini-batches per epoch, each of PPO's size (0: PPO's count, the whole rollout)
        self.ae_mini_batches = ae_mini_batches or self.num_mini_batches
        #: torch threads during the update (0: leave as is; "auto": the fastest by measurement on a
        #: CPU learner, update_threads.py); rollouts keep the cores for physics
        self.update_threads = update_threads
        self.thread_chooser = (
            ThreadChooser(candidate_threads())
            if update_threads == "auto" and torch.device(self.device).type == "cpu"
            else None
        )
        self.ae = self._raw_actor.autoencoder
        self._raw_critic.attach_autoencoder(self.ae)
        # PPO's optimizer must not own the autoencoder (it gets no PPO gradient, but Adam state would be kept)
        ae_ids = {id(p) for p in self.ae.parameters()}
        for g in self.optimizer.param_groups:
            g["params"] = [p for p in g["params"] if id(p) not in ae_ids]
        #: "follow_ppo": the autoencoder's rate is PPO's current rate x ae_learning_rate / learning_rate
        self.ae_lr_schedule = ae_lr_schedule
        self.ae_optimizer = torch.optim.Adam(self.ae.parameters(), lr=ae_learning_rate)
        self.ae_max_grad_norm = ae_max_grad_norm
        self.ae_weights = AutoencoderLossWeights(**(ae_weights or {}))
        #: updates over which both learning rates ramp up from 1/N of their value (0: none); set for warm
        #: starts, whose fresh Adam moves every weight by about ±lr per step at first (see warm_up_learning_rates)
        self.lr_warmup_updates = 0
        self._updates_done = 0  # counted while ramping only
        self._base_lr = self.learning_rate
        self._base_ae_lr = ae_learning_rate
        #: updates over which the actor's action prior (if it has one) ramps from 0 to 1
        self.prior_ramp_updates = prior_ramp_updates

    def warm_up_learning_rates(self) -> None:
        """Cap the learning rates at ``(k+1)/N`` of their set values for the k-th of N first updates.

        A fresh Adam's first steps have size ``lr`` on every weight whatever the gradient (its
        second-moment estimate starts from one sample): from a trained policy at PPO's 1e-3 one
        update moved the actor's first layer by 3.7 % and took success from 89.6 to 51.4 %
        (docs/training_log.md, `loco_v8`). The adaptive schedule still lowers PPO's rate as it likes.
        """
        if self._updates_done >= self.lr_warmup_updates:
            return
        ramp = (self._updates_done + 1) / self.lr_warmup_updates
        self.learning_rate = min(self.learning_rate, ramp * self._base_lr)
        for g in self.optimizer.param_groups:
            g["lr"] = self.learning_rate
        for g in self.ae_optimizer.param_groups:
            g["lr"] = ramp * self._base_ae_lr
        self._updates_done += 1

    def act(self, obs: TensorDict) -> torch.Tensor:
        """PPO's act with the robot latent encoded once and carried along with the observation."""
        obs = obs.copy()  # shallow: the env's own TensorDict is left as it is
        obs[LATENT_KEY] = self.ae.encode("robot", obs[OBS_GROUP["robot"]]).detach()
        if self._raw_actor.prior_joints:
            obs[PRIOR_KEY] = self._raw_actor.action_prior(obs[LATENT_KEY])
        return super().act(obs)

    def step_action_prior(self) -> None:
        """The action prior's weight one ramp step further (after an update: the rollout and its
        update see one weight)."""
        actor = self._raw_actor
        if actor.prior_joints:
            actor.prior_weight.add_(1.0 / self.prior_ramp_updates).clamp_(max=1.0)

    def update(self) -> dict[str, float]:
        # take the rollout's observations before PPO.update clears the storage
        observations = (
            self.storage.observations.exclude(LATENT_KEY, PRIOR_KEY).flatten(0, 1).clone()
        )
        threads = torch.get_num_threads()
        self.warm_up_learning_rates()
        try:
            if self.update_threads == "auto" and self.thread_chooser is not None:
                return self.thread_chooser.run(
                    lambda: self._update(observations), torch.set_num_threads
                )
            if isinstance(self.update_threads, int) and self.update_threads > 0:
                torch.set_num_threads(self.update_threads)
            return self._update(observations)
        finally:
            torch.set_num_threads(threads)
            self.step_action_prior()

    def _update(self, observations: TensorDict) -> dict[str, float]:
        loss_dict = super().update()
        if self.ae_lr_schedule == "follow_ppo":
            for g in self.ae_optimizer.param_groups:
                g["lr"] = self.learning_rate * self._base_ae_lr / self._base_lr
        loss_dict.update(self.update_autoencoder(observations))
        return loss_dict

    def update_autoencoder(self, observations: TensorDict) -> dict[str, float]:
        n = observations.batch_size[0]
        mb = max(1, n // self.num_mini_batches)
        sums: dict[str, float] = {}
        count = 0
        for _ in range(self.ae_epochs):
            perm = torch.randperm(n, device=self.device)
            for i in range(self.ae_mini_batches):
                idx = perm[i * mb : (i + 1) * mb]
                with torch.autocast(
                    torch.device(self.device).type,
                    dtype=torch.bfloat16,
                    enabled=self.ae_mixed_precision,
                ):
                    loss, parts = autoencoder_losses(self.ae, observations[idx], self.ae_weights)
                self.ae_optimizer.zero_grad()
                loss.backward()
                if self.is_multi_gpu:  # one autoencoder on every rank: average its gradients
                    reduce_gradients_in_buckets(
                        self.ae.parameters(), self.gpu_world_size, self.grad_reduce_bucket_mb
                    )
                torch.nn.utils.clip_grad_norm_(self.ae.parameters(), self.ae_max_grad_norm)
                self.ae_optimizer.step()
                for k, v in parts.items():
                    sums[k] = sums.get(k, 0.0) + float(v.detach())
                count += 1
        # The encoders are submodules of the actor: gradients left on them would count in rsl-rl's
        # clip over actor.parameters() in the next PPO update (PPO's optimizer never zeroes them) and
        # shrink every PPO step.
        self.ae_optimizer.zero_grad(set_to_none=True)
        return {k: v / count for k, v in sums.items()}

    def save(self) -> dict:
        d = super().save()
        d["ae_optimizer_state_dict"] = self.ae_optimizer.state_dict()
        return d

    def load(self, loaded_dict: dict, load_cfg: dict | None, strict: bool) -> bool:
        it = super().load(loaded_dict, load_cfg, strict)
        if "ae_optimizer_state_dict" in loaded_dict and (
            load_cfg is None or load_cfg.get("optimizer")
        ):
            self.ae_optimizer.load_state_dict(loaded_dict["ae_optimizer_state_dict"])
        return it
