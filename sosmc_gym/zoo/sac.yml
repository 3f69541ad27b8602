# RL Baselines3 Zoo hyperparameters for SAC on the sosmc-gym ids (top-level keys: env ids).
#   python -m rl_zoo3.train --algo sac --env RTRobotResidual-v0 --gym-packages sosmc_gym \
#       -conf "$(python -c 'import sosmc_gym.zoo as z; print(z.hyperparams_path("sac"))')"
# Values from sosmc_gym.baselines.hyperparams (HYPERPARAMS, one env), env_kwargs the table's training reward,
# n_timesteps the training script's default budget (no SAC agent is shipped: these entries are untuned
# starting points). The direct ids train on ScaledObservation; the rigid id takes the direct entry.
# tests/test_zoo.py checks that these values equal the table's.

RTRobotResidual-v0:
  n_envs: 1
  n_timesteps: !!float 5e5
  policy: 'MlpPolicy'
  learning_rate: !!float 3e-4
  buffer_size: 200000
  learning_starts: 2000
  batch_size: 256
  tau: 0.005
  gamma: 0.98
  train_freq: 1
  gradient_steps: 1
  ent_coef: 'auto'
  policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-2.0)"
  env_kwargs:
    reward: quadratic
    reward_length_scale: !!float 1e-4
    reward_clip: 20.0
    divergence_penalty: false

RTRobot-v0:
  n_envs: 1
  n_timesteps: !!float 5e5
  policy: 'MlpPolicy'
  env_wrapper: sosmc_gym.envs.wrappers.ScaledObservation
  learning_rate: !!float 3e-4
  buffer_size: 200000
  learning_starts: 2000
  batch_size: 256
  tau: 0.005
  gamma: 0.98
  train_freq: 1
  gradient_steps: 1
  ent_coef: 'auto'
  policy_kwargs: "dict(net_arch=[128, 128], log_std_init=-4.0)"
  env_kwargs:
    reward: log
    reward_length_scale: !!float 1e-4
    reward_clip: 20.0
    divergence_penalty: 16.0

RTRobotRigid-v0:
  n_envs: 1
  n_timesteps: !!float 5e5
  policy: 'MlpPolicy'
  env_wrapper: sosmc_gym.envs.wrappers.ScaledObservation
  learning_rate: !!float 3e-4
  buffer_size: 200000
  learning_starts: 2000
  batch_size: 256
  tau: 0.005
  gamma: 0.98
  train_freq: 1
  gradient_steps: 1
  ent_coef: 'auto'
  policy_kwargs: "dict(net_arch=[128, 128], log_std_init=-4.0)"
  env_kwargs:
    reward: log
    reward_length_scale: !!float 1e-4
    reward_clip: 20.0
    divergence_penalty: 16.0
