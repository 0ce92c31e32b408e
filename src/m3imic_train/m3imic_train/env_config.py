"""The tracking environment's configuration: dataclasses <-> plain dicts (the run's YAML).

Its own module so that the run configuration (:mod:`m3imic_train.config`)
imports it without the environment (MuJoCo physics, tensordict), and the
environment (:mod:`m3imic_train.env`) is built from it: config -> env_config <- env.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields

from m3imic_core import robot
from m3imic_train import terms
from m3imic_train.curriculum import CurriculumConfig


@dataclass
class ResetNoise:
    """Uniform noise on the reference state used for reset.

    Pose noise: the method's values. Root-velocity noise: BeyondMimic's and the authors' (the
    method's paper gives none); a robot reset at exactly the reference's speed never learns to
    catch up with a reference that is faster than it is, which is the start-from-rest case.
    """

    xy: float = 0.05  # m
    z: float = 0.01  # m
    roll_pitch: float = 0.1  # rad
    yaw: float = 0.2  # rad
    joints: float = 0.1  # rad
    lin_xy: float = 0.5  # m/s, world frame
    lin_z: float = 0.2  # m/s
    ang_roll_pitch: float = 0.52  # rad/s
    ang_yaw: float = 0.78  # rad/s
    #: fraction of resets that start the robot still: the reference's pose (with the noise above) at
    #: zero velocity, as a robot standing in a clip's first pose when the clip starts (``make demo``)
    still: float = 0.0

    @classmethod
    def off(cls) -> ResetNoise:
        return cls(**{f.name: 0.0 for f in fields(cls)})


@dataclass
class PushConfig:
    interval_s: tuple[float, float] = (1.0, 3.0)
    lin_xy: float = 0.5  # m/s
    lin_z: float = 0.2
    ang_roll_pitch: float = 0.52  # rad/s
    ang_yaw: float = 0.78


@dataclass
class EnvConfig:
    num_envs: int = 64
    #: physics: ``rollout`` (mujoco.rollout threads, CPU) or ``warp`` (MuJoCo Warp on the learner's device)
    physics_backend: str = "rollout"
    nthread: int = 2  # rollout worker threads
    seed: int = 0
    episode_length_s: float = robot.EPISODE_LENGTH_S
    #: domain randomisation (friction, masses, CoM, default-pose offsets, pushes)
    randomize: bool = True
    observation_noise: bool = True
    default_joint_offset: float = 0.01  # rad
    #: clamp position targets, as the policy node does before it commands them (the deployed
    #: action -> target map; off only to reproduce the first locomotion runs)
    clamp_targets: bool = True
    #: to which range (``robot.TARGET_LIMITS``): "soft" (90 % of the joint range: caps the torque
    #: toward a limit), "hard" (the joint range) or "effort" (the range widened by effort / kp: the
    #: force range alone bounds the torque); the artifact records it and the node clamps to the same
    target_limits: str = "soft"
    #: the actor's proprioception carries the reference root's motion over the window (the option
    #: beyond the method, ``m3imic_core.layout``); the artifact records it and the node builds it
    reference_root_motion: bool = False
    #: the actor's proprioception carries the reference pelvis position in the robot pelvis frame
    #: (how far behind it is; BeyondMimic's actor input), after the root motion if both are chosen.
    #: Deployed, the policy node needs the pelvis's odometry for it (``odometry_topic``)
    anchor_position_error: bool = False
    reset_noise: ResetNoise = field(default_factory=ResetNoise)
    pushes: PushConfig = field(default_factory=PushConfig)
    curriculum: CurriculumConfig = field(default_factory=CurriculumConfig)
    terminations: terms.TerminationConfig = field(default_factory=terms.TerminationConfig)
    reward_weights: dict[str, float] = field(
        default_factory=lambda: {k: w for k, (_, w, _) in terms.REWARD_TERMS.items()}
    )
    #: kernel widths of the exp(-err/σ²) terms (m, rad, m/s, rad/s); the method's by default
    reward_sigmas: dict[str, float] = field(
        default_factory=lambda: {k: sg for k, (_, _, sg) in terms.REWARD_TERMS.items() if sg > 0.0}
    )

    def evaluation(self) -> EnvConfig:
        """The same task with curriculum, randomisation, noise and pushes off."""
        c = EnvConfig(**{**asdict(self)})
        c.reset_noise = ResetNoise.off()
        c.pushes = PushConfig(**asdict(self.pushes))
        c.curriculum = CurriculumConfig(**{**asdict(self.curriculum), "enabled": False})
        c.terminations = terms.TerminationConfig(**asdict(self.terminations))
        c.randomize = False
        c.observation_noise = False
        c.default_joint_offset = 0.0
        return c


def config_from_dict(d: dict) -> EnvConfig:
    d = dict(d)
    d["reset_noise"] = ResetNoise(**d.get("reset_noise", {}))
    d["pushes"] = PushConfig(
        **{k: tuple(v) if isinstance(v, list) else v for k, v in d.get("pushes", {}).items()}
    )
    d["curriculum"] = CurriculumConfig(**d.get("curriculum", {}))
    d["terminations"] = terms.TerminationConfig(**d.get("terminations", {}))
    return EnvConfig(**d)
