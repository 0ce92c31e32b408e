"""Networks of M3imic: modality autoencoders, actor and asymmetric critic.

* :class:`MultiModalAutoencoder` — one encoder per modality (robot 290,
  human 1260, ee 450 -> 512 -> 256 -> 128 -> 64 latent, ELU) and mirrored
  decoders. Trained only by the autoencoder loss (reconstruction, alignment,
  consistency; see :mod:`m3imic_train.algorithm`).
* :class:`M3imicActor` / :class:`M3imicCritic` — rsl-rl ``MLPModel``
  subclasses. The actor sees ``normalise([z || proprioception])``, the
  critic ``normalise([z || privileged state])``. ``z`` is the robot-modality
  latent, DETACHED, as in the reference implementation: PPO gradients never
  reach the encoders, which is what lets any encoder drive the same actor at
  deployment. The autoencoder is a submodule of the actor (so its weights
  travel in the actor's checkpoint); the critic holds a plain reference.

Why ``z`` is normalised too: the alignment term pulls the three latents
together, and the cheapest way to do that is to shrink them; in a first run
(``runs/loco_v2``) ``|z|`` settled at 0.27 against proprioception of unit
scale, and the actor ignored it (zeroing the reference window changed the
action by 2 %) — it could not see the motion it was asked to track. The
running normaliser makes the latent's scale irrelevant to the actor.
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn as nn
from rsl_rl.models import MLPModel
from rsl_rl.modules import EmpiricalNormalization
from tensordict import TensorDict

from m3imic_core import layout, robot
from m3imic_core.numpy_policy import prior_frame

OBS_GROUP = {"robot": "ref_robot", "human": "ref_human", "ee": "ref_ee"}

#: observation key under which :class:`~m3imic_train.algorithm.M3imicPPO` stores
#: the robot latent it computed once per rollout step, so the actor, the critic
#: and all PPO epochs reuse it instead of re-running the encoder (it is exact:
#: the autoencoder only changes after the PPO epochs of an update).
LATENT_KEY = "z_robot"
#: the same for the action prior of the robot latent (exact too: it depends on the latent and the
#: robot decoder only)
PRIOR_KEY = "action_prior"


def mlp(sizes: list[int], last_activation: bool = False) -> nn.Sequential:
    layers: list[nn.Module] = []
    for i in range(len(sizes) - 1):
        layers.append(nn.Linear(sizes[i], sizes[i + 1]))
        if i < len(sizes) - 2 or last_activation:
            layers.append(nn.ELU())
    return nn.Sequential(*layers)


class MultiModalAutoencoder(nn.Module):
    def __init__(self, hidden: tuple[int, ...] = (512, 256, 128), latent: int = layout.LATENT_DIM):
        super().__init__()
        self.latent_dim = latent
        self.encoders = nn.ModuleDict(
            {m: mlp([layout.WINDOW_DIMS[m], *hidden, latent]) for m in layout.MODALITIES}
        )
        self.decoders = nn.ModuleDict(
            {m: mlp([latent, *reversed(hidden), layout.WINDOW_DIMS[m]]) for m in layout.MODALITIES}
        )

    def encode(self, modality: str, window: torch.Tensor) -> torch.Tensor:
        return self.encoders[modality](window)

    def decode(self, modality: str, z: torch.Tensor) -> torch.Tensor:
        return self.decoders[modality](z)


class _LatentInputModel(MLPModel):
    """rsl-rl ``MLPModel`` on ``normalise([z || obs groups])``; subclasses say where ``z`` comes from."""

    def __init__(self, obs: TensorDict, obs_groups: dict, obs_set: str, output_dim: int, **kwargs):
        self._latent_dim = layout.LATENT_DIM  # read by MLPModel.__init__ through _get_latent_dim
        super().__init__(obs, obs_groups, obs_set, output_dim, **kwargs)
        _normalise_latent_too(self)

    def _z(self, obs: TensorDict) -> torch.Tensor:
        raise NotImplementedError

    def _get_latent_dim(self) -> int:
        return self.obs_dim + self._latent_dim

    def get_latent(self, obs: TensorDict, masks=None, hidden_state=None) -> torch.Tensor:
        return self.obs_normalizer(_input(self, obs, self._z(obs)))

    def update_normalization(self, obs: TensorDict) -> None:
        if self.obs_normalization:
            with torch.no_grad():
                self.obs_normalizer.update(_input(self, obs, self._z(obs)))  # type: ignore[operator]


def decoded_next_frame(decoder: nn.Module, z: torch.Tensor) -> torch.Tensor:
    """(B, 29) reference joints one frame ahead, from the robot decoder's window of ``z`` (the
    frame the next step tracks: ``layout.PRIOR_FRAME_WEIGHTS`` of the window's first two)."""
    return prior_frame(decoder(z))


class M3imicActor(_LatentInputModel):
    """Gaussian actor on ``[z.detach() || normalise(proprio)]``, ``z`` from the active modality's encoder.

    With ``prior_joints`` (``action_prior`` in the config) its mean is the MLP's output plus
    ``prior_weight * prior_gain * (decoded reference - default pose)``: the reference's joints as a
    prior the network corrects, from the latent alone, so every modality gets it.
    """

    def __init__(
        self,
        obs: TensorDict,
        obs_groups: dict,
        obs_set: str,
        output_dim: int,
        ae_hidden: tuple[int, ...] = (512, 256, 128),
        prior_joints: tuple[int, ...] | list[int] = (),
        **kwargs,
    ):
        super().__init__(obs, obs_groups, obs_set, output_dim, **kwargs)
        self.autoencoder = MultiModalAutoencoder(tuple(ae_hidden))
        #: modality whose latent drives the actor (robot during training)
        self.modality = "robot"
        self.prior_joints = tuple(prior_joints)
        if self.prior_joints:
            gain = torch.zeros(robot.NUM_JOINTS)
            idx = list(self.prior_joints)
            gain[idx] = torch.as_tensor(1.0 / robot.ACTION_SCALE[idx], dtype=torch.float32)
            #: per joint: 1 / action_scale on the prior's joints, 0 elsewhere
            self.register_buffer("prior_gain", gain)
            #: the ramp from 0 to 1 (M3imicPPO steps it after each update); saved with the weights
            self.register_buffer("prior_weight", torch.zeros(()))
            self.register_buffer(
                "prior_default_q", torch.as_tensor(robot.DEFAULT_JOINT_POS, dtype=torch.float32)
            )

    def _z(self, obs: TensorDict) -> torch.Tensor:
        if self.modality == "robot" and LATENT_KEY in obs.keys():
            return obs[LATENT_KEY]
        return self.autoencoder.encode(self.modality, obs[OBS_GROUP[self.modality]]).detach()

    def action_prior(self, z: torch.Tensor) -> torch.Tensor:
        """(B, 29) what the prior adds to the mean for latent ``z`` (no gradient: a fixed input)."""
        with torch.no_grad():
            q = decoded_next_frame(self.autoencoder.decoders["robot"], z)
            return self.prior_weight * self.prior_gain * (q - self.prior_default_q)

    def forward(self, obs, masks=None, hidden_state=None, stochastic_output: bool = False):
        if not self.prior_joints:
            return super().forward(obs, masks, hidden_state, stochastic_output)
        z = self._z(obs)
        mean = self.mlp(self.obs_normalizer(_input(self, obs, z)))
        mean = mean + (obs[PRIOR_KEY] if PRIOR_KEY in obs.keys() else self.action_prior(z))
        if stochastic_output:
            self.distribution.update(mean)
            return self.distribution.sample()
        return self.distribution.deterministic_output(mean)


class M3imicCritic(_LatentInputModel):
    """Value function on ``[z_robot.detach() || normalise(privileged)]``."""

    def __init__(self, obs: TensorDict, obs_groups: dict, obs_set: str, output_dim: int, **kwargs):
        super().__init__(obs, obs_groups, obs_set, output_dim, **kwargs)
        self._autoencoder: MultiModalAutoencoder | None = (
            None  # set by the algorithm; not a submodule
        )

    def attach_autoencoder(self, ae: MultiModalAutoencoder) -> None:
        object.__setattr__(self, "_autoencoder", ae)

    def _z(self, obs: TensorDict) -> torch.Tensor:
        if LATENT_KEY in obs.keys():
            return obs[LATENT_KEY]
        assert self._autoencoder is not None, "critic needs the actor's autoencoder"
        return self._autoencoder.encode("robot", obs["ref_robot"]).detach()


def _normalise_latent_too(model: MLPModel) -> None:
    """Widen rsl-rl's observation normaliser to cover [z || obs]."""
    if model.obs_normalization:
        model.obs_normalizer = EmpiricalNormalization(model.obs_dim + layout.LATENT_DIM)


def _input(model: MLPModel, obs: TensorDict, z: torch.Tensor) -> torch.Tensor:
    return torch.cat([z, *(obs[g] for g in model.obs_groups)], dim=-1)


class DeployedPrior(nn.Module):
    """The action prior as shipped: ``gain * (q_next - default pose)`` with the ramp's weight folded
    into ``gain`` (artifact tensors ``prior.decoder.*`` and ``prior.gain``). ``q_next`` is
    :func:`prior_frame` as one constant matrix on the decoded window (as in the ONNX graph), which
    TorchScript compiles where the NumPy-typed function is not."""

    def __init__(self, decoder: nn.Module, gain: torch.Tensor):
        import copy

        super().__init__()
        self.decoder = copy.deepcopy(decoder)
        self.register_buffer("gain", gain.detach().clone())
        self.register_buffer(
            "default_q", torch.as_tensor(robot.DEFAULT_JOINT_POS, dtype=torch.float32)
        )
        pick = prior_frame(np.eye(layout.WINDOW_DIMS["robot"], dtype=np.float32))
        self.register_buffer("pick", torch.as_tensor(pick, dtype=torch.float32))

    def forward(self, latent: torch.Tensor) -> torch.Tensor:
        return self.gain * (self.decoder(latent) @ self.pick - self.default_q)


class DeployedPolicy(nn.Module):
    """What ships: the three encoders, the proprioception normaliser and the actor mean (with the
    action prior, if the actor has one: :class:`DeployedPrior`).

    ``forward(window, proprio, modality)`` with ``modality`` an index into
    ``layout.MODALITIES``; scripted with TorchScript by ``m3imic-export``.
    ``encode(window, modality)`` gives the latent and ``act(latent, proprio)``
    the normaliser + actor mean on ``[z || proprio]``; ``forward`` is exactly
    ``act(encode(...), proprio)`` (the same operations), so a deployment may
    encode a reference window once on arrival and run only ``act`` per tick.
    """

    def __init__(self, actor: M3imicActor):
        super().__init__()
        import copy

        ae = actor.autoencoder
        self.enc_robot = copy.deepcopy(ae.encoders["robot"])
        self.enc_human = copy.deepcopy(ae.encoders["human"])
        self.enc_ee = copy.deepcopy(ae.encoders["ee"])
        self.normalizer = copy.deepcopy(actor.obs_normalizer)
        self.mlp = copy.deepcopy(actor.mlp)
        self.prior = (
            DeployedPrior(ae.decoders["robot"], actor.prior_weight * actor.prior_gain)
            if actor.prior_joints
            else None
        )

    @torch.jit.export
    def encode(self, window: torch.Tensor, modality: int) -> torch.Tensor:
        if modality == 0:
            return self.enc_robot(window)
        if modality == 1:
            return self.enc_human(window)
        if modality == 2:
            return self.enc_ee(window)
        raise ValueError("modality index must be 0 (robot), 1 (human) or 2 (ee)")

    @torch.jit.export
    def act(self, latent: torch.Tensor, proprio: torch.Tensor) -> torch.Tensor:
        a = self.mlp(self.normalizer(torch.cat([latent, proprio], dim=-1)))
        if self.prior is not None:
            a = a + self.prior(latent)
        return a

    def forward(self, window: torch.Tensor, proprio: torch.Tensor, modality: int) -> torch.Tensor:
        return self.act(self.encode(window, modality), proprio)


def actor_key(deployed_key: str) -> str:
    """The :class:`M3imicActor` state-dict key that a :class:`DeployedPolicy` key was copied from
    (kept beside ``DeployedPolicy.__init__``, whose copies it inverts): ``enc_<m>.*`` is
    ``autoencoder.encoders.<m>.*``, ``normalizer.*`` is ``obs_normalizer.*``, ``mlp.*`` is itself."""
    head, _, rest = deployed_key.partition(".")
    if head.startswith("enc_"):
        return f"autoencoder.encoders.{head[4:]}.{rest}"
    if head == "normalizer":
        return f"obs_normalizer.{rest}"
    return deployed_key
