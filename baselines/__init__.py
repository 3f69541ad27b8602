"""RL baselines of sosmc-gym on Stable-Baselines3: training entry point, hyperparameter table, shipped models."""
