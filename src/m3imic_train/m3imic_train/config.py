"""The whole training run as one config (dataclasses <-> YAML).

The YAML is written beside every checkpoint, so a run can always be
reproduced or resumed with the settings it was made with.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from pathlib import Path

import yaml

from m3imic_core import robot
from m3imic_train.env_config import EnvConfig, config_from_dict

NETWORK_SIZES = {
    "default": {"encoder": [512, 256, 128], "policy": [512, 256, 128]},
    "large": {"encoder": [1024, 512, 256], "policy": [1024, 512, 256]},
}


@dataclass
class PPOConfig:
    """Method values (rsl-rl PPO arguments)."""

    num_steps_per_env: int = 24
    num_learning_epochs: int = 5
    num_mini_batches: int = 4
    clip_param: float = 0.2
    value_loss_coef: float = 1.0
    use_clipped_value_loss: bool = True
    entropy_coef: float = 0.005
    gamma: float = 0.99
    lam: float = 0.95
    learning_rate: float = 1e-3
    schedule: str = "adaptive"
    desired_kl: float = 0.01
    max_grad_norm: float = 1.0
    init_std: float = 1.0
    ae_learning_rate: float = 1e-3
    #: "follow_ppo" (the method's one optimizer): the AE's rate is PPO's adaptive rate x ae_learning_rate /
    #: learning_rate; "fixed": ae_learning_rate throughout (before `loco_v9`; let the latent drift, algorithm.py)
    ae_lr_schedule: str = "follow_ppo"
    ae_epochs: int = 5  # autoencoder passes over each rollout (method: same as PPO epochs)
    #: autoencoder mini-batches per epoch, each the size of PPO's (0: PPO's count, every sample of the
    #: rollout, the method); fewer train it on that share of the rollout's samples per update
    ae_mini_batches: int = 0
    #: torch threads for the update: "auto" (the fastest of 1, 2, 4, ... cores by the measured update
    #: time, re-checked every 20 updates: update_threads.py), or a count (0: as torch_threads)
    update_threads: int | str = "auto"
    warm_start_lr_ramp: int = (
        50  # after --init-from: updates over which the fresh optimizers' rates ramp up
    )
    ae_mixed_precision: bool = True  # bfloat16 autocast for the AE update where bf16 is native (AVX512-BF16/AMX, GPUs): ~2x

    def __post_init__(self) -> None:
        ut = self.update_threads
        if not (ut == "auto" or (isinstance(ut, int) and not isinstance(ut, bool) and ut >= 0)):
            raise ValueError(f"ppo.update_threads: {ut!r} is not 'auto' or a count >= 0")
        if not (
            isinstance(self.ae_mini_batches, int)
            and 0 <= self.ae_mini_batches <= self.num_mini_batches
        ):
            raise ValueError(
                f"ppo.ae_mini_batches: {self.ae_mini_batches!r} is not a count from 0 to "
                f"ppo.num_mini_batches ({self.num_mini_batches})"
            )
        if self.ae_lr_schedule not in ("follow_ppo", "fixed"):
            raise ValueError(
                f"ppo.ae_lr_schedule: {self.ae_lr_schedule!r} is not 'follow_ppo' or 'fixed'"
            )


#: joints an action prior can cover (``action_prior.joints``)
PRIOR_JOINTS = {
    "none": (),
    "arms": tuple(robot.JOINT_GROUPS["arms"]),
    "upper": (*robot.JOINT_GROUPS["waist"], *robot.JOINT_GROUPS["arms"]),
}
PRIOR_JOINTS["all"] = tuple(range(robot.NUM_JOINTS))


@dataclass
class ActionPriorConfig:
    """The reference's joints, decoded from the latent, added to the actor's mean (an option beyond
    the method; off by default): ``a = MLP(...) + w * (D_robot(z) - q_default) / action_scale`` on
    ``joints``, so a zero output holds the reference's pose there and the network learns the
    correction. ``w`` ramps from 0 to 1 over ``ramp_updates`` PPO updates, so that a warm start
    trained without it is not thrown off at once (docs/training_log.md, `general_v19`)."""

    joints: str = "none"  # none | arms | upper (waist and arms) | all
    ramp_updates: int = 100

    def __post_init__(self) -> None:
        if self.joints not in PRIOR_JOINTS:
            raise ValueError(
                f"action_prior.joints: {self.joints!r} is not one of {sorted(PRIOR_JOINTS)}"
            )
        if not (isinstance(self.ramp_updates, int) and self.ramp_updates >= 1):
            raise ValueError(
                f"action_prior.ramp_updates: {self.ramp_updates!r} is not a count >= 1"
            )


@dataclass
class TrainConfig:
    dataset: str = "data/m3imic_dataset"
    split: str = "train"
    clips: list[str] = field(default_factory=list)  # restrict to these clip ids/names (empty: all)
    max_clips: int = 0
    run_dir: str = "runs/m3imic"
    iterations: int = 1000
    save_interval: int = 25
    keep_last: int = 3  # checkpoints kept besides every keep_every-th (0: keep all)
    keep_every: int = 500
    network: str = "default"
    seed: int = 0
    torch_threads: int = 1
    #: the learner's device: cpu | cuda[:k] | auto; the warp physics (env.physics_backend) runs there too
    device: str = "cpu"
    env: EnvConfig = field(default_factory=EnvConfig)
    ppo: PPOConfig = field(default_factory=PPOConfig)
    action_prior: ActionPriorConfig = field(default_factory=ActionPriorConfig)

    def to_yaml(self, path: str | Path) -> None:
        Path(path).write_text(yaml.safe_dump(asdict(self), sort_keys=False))

    @classmethod
    def from_dict(cls, d: dict) -> TrainConfig:
        d = dict(d)
        env = config_from_dict(d.pop("env", {}))
        ppo = PPOConfig(**d.pop("ppo", {}))
        prior = ActionPriorConfig(**d.pop("action_prior", {}))
        return cls(**d, env=env, ppo=ppo, action_prior=prior)

    @classmethod
    def from_yaml(cls, path: str | Path) -> TrainConfig:
        try:
            d = yaml.safe_load(Path(path).read_text()) or {}
        except (OSError, yaml.YAMLError) as e:
            raise ValueError(f"{path}: cannot read config ({e})") from None
        try:
            return cls.from_dict(d)
        except TypeError as e:
            raise ValueError(f"{path}: {e}") from None

    def rsl_rl_cfg(self) -> dict:
        """The dictionary rsl-rl's runner and PPO are built from."""
        sizes = NETWORK_SIZES[self.network]
        p = self.ppo
        dist = {"class_name": "GaussianDistribution", "init_std": p.init_std, "std_type": "log"}
        return {
            "algorithm": {
                "class_name": "m3imic_train.algorithm:M3imicPPO",
                "num_learning_epochs": p.num_learning_epochs,
                "num_mini_batches": p.num_mini_batches,
                "clip_param": p.clip_param,
                "gamma": p.gamma,
                "lam": p.lam,
                "value_loss_coef": p.value_loss_coef,
                "entropy_coef": p.entropy_coef,
                "learning_rate": p.learning_rate,
                "max_grad_norm": p.max_grad_norm,
                "use_clipped_value_loss": p.use_clipped_value_loss,
                "schedule": p.schedule,
                "desired_kl": p.desired_kl,
                "ae_learning_rate": p.ae_learning_rate,
                "ae_lr_schedule": p.ae_lr_schedule,
                "ae_epochs": p.ae_epochs,
                "ae_mini_batches": p.ae_mini_batches,
                "update_threads": p.update_threads,
                "ae_mixed_precision": p.ae_mixed_precision,
                "prior_ramp_updates": self.action_prior.ramp_updates,
            },
            "actor": {
                "class_name": "m3imic_train.models:M3imicActor",
                "hidden_dims": sizes["policy"],
                "ae_hidden": sizes["encoder"],
                "prior_joints": list(PRIOR_JOINTS[self.action_prior.joints]),
                "activation": "elu",
                "obs_normalization": True,
                "distribution_cfg": dist,
            },
            "critic": {
                "class_name": "m3imic_train.models:M3imicCritic",
                "hidden_dims": sizes["policy"],
                "activation": "elu",
                "obs_normalization": True,
            },
            "obs_groups": {"actor": ["proprio"], "critic": ["privileged"]},
            "num_steps_per_env": p.num_steps_per_env,
            "save_interval": self.save_interval,
            "logger": "tensorboard",
            "check_for_nan": True,
        }
