# RL Baselines3 Zoo hyperparameters for PPO on the sosmc-gym ids (top-level keys: env ids).
#   python -m rl_zoo3.train --algo ppo --env RTRobotResidual-v0 --gym-packages sosmc_gym \
#       -conf "$(python -c 'import sosmc_gym.zoo as z; print(z.hyperparams_path("ppo"))')"
# Values from sosmc_gym.baselines.hyperparams (HYPERPARAMS, the --vec dummy path: 8 envs x 400 steps per rollout),
# env_kwargs the table's training reward (TRAIN_ENV, TRAIN_ENV_DIRECT), n_timesteps the budgets of the agents
# shipped before suite 2.0 (ppo_residual_sosmc: 3e6, ppo_direct: 2.5e6). The direct ids train on ScaledObservation (the project's
# direct agents' input: 17 features); the rigid id has no tuned entry of its own and takes the direct one.
# tests/test_zoo.py checks that these values equal the table's.

# the residual task: SOSMC gamma = 100 in the loop, the agent adds a bounded residual (ppo_residual_sosmc)
RTRobotResidual-v0:
  n_envs: 8
  n_timesteps: !!float 3e6
  policy: 'MlpPolicy'
  n_steps: 400
  batch_size: 400
  n_epochs: 10
  learning_rate: !!float 3e-4
  gamma: 0.98
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  max_grad_norm: 0.5
  policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-1.5, activation_fn=nn.Tanh)"
  env_kwargs:
    reward: quadratic
    reward_length_scale: !!float 1e-4
    reward_clip: 20.0
    divergence_penalty: false

# the direct task on the robot with motors (ppo_direct)
RTRobot-v0:
  n_envs: 8
  n_timesteps: !!float 2.5e6
  policy: 'MlpPolicy'
  env_wrapper: sosmc_gym.envs.wrappers.ScaledObservation
  n_steps: 400
  batch_size: 400
  n_epochs: 10
  learning_rate: !!float 3e-4
  gamma: 0.98
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  max_grad_norm: 0.5
  policy_kwargs: "dict(net_arch=[128, 128], log_std_init=-1.0, activation_fn=nn.Tanh)"
  env_kwargs:
    reward: log
    reward_length_scale: !!float 1e-4
    reward_clip: 20.0
    divergence_penalty: 16.0

# the direct task on the rigid plant (no tuned entry: the direct one)
RTRobotRigid-v0:
  n_envs: 8
  n_timesteps: !!float 2.5e6
  policy: 'MlpPolicy'
  env_wrapper: sosmc_gym.envs.wrappers.ScaledObservation
  n_steps: 400
  batch_size: 400
  n_epochs: 10
  learning_rate: !!float 3e-4
  gamma: 0.98
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  max_grad_norm: 0.5
  policy_kwargs: "dict(net_arch=[128, 128], log_std_init=-1.0, activation_fn=nn.Tanh)"
  env_kwargs:
    reward: log
    reward_length_scale: !!float 1e-4
    reward_clip: 20.0
    divergence_penalty: 16.0
