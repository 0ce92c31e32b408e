dataset: data/m3imic_dataset
split: train
clips: []
max_clips: 0
run_dir: runs/general_v8
iterations: 20000
save_interval: 10
keep_last: 10
keep_every: 100
network: default
seed: 0
torch_threads: 1
device: cpu
env:
  num_envs: 512
  physics_backend: rollout
  nthread: 2
  seed: 0
  episode_length_s: 10.0
  randomize: true
  observation_noise: true
  default_joint_offset: 0.01
  clamp_targets: true
  target_limits: hard
  reference_root_motion: true
  reset_noise:
    xy: 0.05
    z: 0.01
    roll_pitch: 0.1
    yaw: 0.2
    joints: 0.1
    lin_xy: 0.5
    lin_z: 0.2
    ang_roll_pitch: 0.52
    ang_yaw: 0.78
    still: 0.2
  pushes:
    interval_s:
    - 1.0
    - 3.0
    lin_xy: 0.5
    lin_z: 0.2
    ang_roll_pitch: 0.52
    ang_yaw: 0.78
  curriculum:
    enabled: true
    ema_rate: 0.0002
    p_max: 0.05
    alpha_min: 0.2
    anneal_steps: 2000000
  terminations:
    anchor_height: 0.25
    gravity_z: 0.8
    end_effector_height: 0.25
    anchor_drift: 1.0
  reward_weights:
    anchor_lin_vel: 1.0
    anchor_orientation: 0.5
    body_position: 1.0
    body_orientation: 1.0
    body_lin_vel: 1.0
    body_ang_vel: 1.0
    action_rate: -0.1
    joint_limit: -10.0
    undesired_contacts: -0.1
    anchor_position: 0.5
    end_effector_height: 3.0
  reward_sigmas:
    anchor_lin_vel: 0.5
    anchor_orientation: 0.4
    body_position: 0.3
    body_orientation: 0.4
    body_lin_vel: 1.0
    body_ang_vel: 3.14
    anchor_position: 1.0
    end_effector_height: 0.1
ppo:
  num_steps_per_env: 24
  num_learning_epochs: 5
  num_mini_batches: 4
  clip_param: 0.2
  value_loss_coef: 1.0
  use_clipped_value_loss: true
  entropy_coef: 0.005
  gamma: 0.99
  lam: 0.95
  learning_rate: 0.001
  schedule: adaptive
  desired_kl: 0.01
  max_grad_norm: 1.0
  init_std: 0.5
  ae_learning_rate: 0.001
  ae_lr_schedule: follow_ppo
  ae_epochs: 1
  ae_mini_batches: 0
  update_threads: auto
  warm_start_lr_ramp: 50
  ae_mixed_precision: true
