"""The pipeline's glue above the packages it joins: checkpoints of any kind as evaluation policies, and the
no-argument demo (distil a student from the shipped teacher, evaluate everything shipped).

Imports common, envs, evaluation, teacher and student; only train.py imports it.
"""
