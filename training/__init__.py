"""Reinforcement learning for swarm_env: an SB3 VecEnv adapter over the batch engine, training,
evaluation with the baselines' rollout loop, and behaviour cloning from a scripted controller.

Submodules import torch and Stable-Baselines3 (the ``train`` extra); this package's ``__init__``
imports nothing heavy, so the ``swarm-env`` CLI can register ``train`` and ``evaluate`` cheaply.
"""
