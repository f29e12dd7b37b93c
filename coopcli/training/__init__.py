"""Training of every learned model (docs/training.md): one supervised torch loop (`supervised`) for
MLP_gap and MLP_acc (`train_mlp`, `rollout_acc`) and MLP_urg (`urgency`); closed-loop training of
MLP_acc (PPO pre-training, GAIL fine-tuning) beside it.

`env` is numpy only (the multi-agent environment, also used for closed-loop measures);
`rl` imports stable-baselines3 and torch (the optional `[rl]` extra) and is imported only by
`coop train acc --method ppo|gail`.
"""
