"""The field's own trainers on this project's env and teacher: rsl_rl (PyTorch; extra `rsl`) and brax.

`peers.rsl_env` (rsl_rl's VecEnv over the MJX env), `peers.rsl_teacher` (the flax teacher as a torch module rsl_rl's
Distillation can load), `peers.rsl_runs` (runner configs), `peers.brax_env` (the env and teacher as brax's training
code takes them). Importing this package imports neither torch nor brax's trainers; its modules do.
"""
