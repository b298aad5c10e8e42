"""The shared bottom layer: machinery with no robotics in it.

    errors      ConfigError, CheckpointError and the one-line field checks every config uses
    configio    frozen-dataclass configs to and from JSON, strictly (unknown keys are errors)
    checkpoint  atomic files and directories, run directories, checkpoint headers, msgpack against a template
    metrics     metric logging (CSV and TensorBoard) and rollout summaries
    trees       checks and reshapes of pytrees
    xla_cpu     XLA:CPU compiler flags for the CPU side of the pipeline

Nothing here imports another package of the project: envs, evaluation, teacher and student import it.
"""
