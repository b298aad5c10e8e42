"""A teacher's weights for an env whose height scan is a subset of the one it was trained with (`--init-from`).

A teacher reads its privileged observation through two first layers (the latent encoder's, on the part after the
proprioception, and the critic's, on all of it) and the normalizer's per-column statistics. For an observation
that keeps every slice but samples fewer scan points, each kept column keeps its row of those layers and its
statistics, and the dropped ones are cut out: the cut network computes what the full one did with every dropped
point at its running mean (normalized 0). PPO then fine-tunes it, e.g. a teacher that sees only the ground near
its body (`--env.height-scan-x -0.3 0.3 7`: the shipped teacher). The other way, a slice the checkpoint never
observed (the delay, `--env.randomization.observe-latency`) is added with zero weights: the network starts as
the checkpoint was, and PPO learns what the new column is worth.

Written by hand: flax has no row surgery of a trained layer, and the points are matched by position, which only
this project's scan grid defines.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from common.errors import CheckpointError
from envs import observations
from envs.config import EnvConfig
from teacher import networks

POINT_TOLERANCE = 1e-4  # [m] two scan points are one where their offsets agree to this


NEW = -1  # subset_columns' mark of a column the source checkpoint never observed
ADDABLE = ("latency",)  # slices a run may observe beyond its checkpoint's (randomization.observe_latency)


def subset_columns(src: EnvConfig, dst: EnvConfig) -> np.ndarray:
    """For each column of `dst`'s privileged observation, its column in `src`'s: the same slices in the same order
    and sizes except the height scan, whose points must all be among `src`'s (matched by their offsets), and
    ADDABLE slices `src` lacks, which may end `dst`'s (their columns NEW)."""
    src_slices, dst_slices = observations.layout(src)["privileged"], observations.layout(dst)["privileged"]
    src_names, dst_names = [n for n, _ in src_slices], [n for n, _ in dst_slices]
    added = [n for n in dst_names[len(src_names) :] if n not in src_names]
    if dst_names[: len(src_names)] != src_names or any(n not in ADDABLE for n in added):
        raise CheckpointError(
            f"observes {src_names}, this run's env {dst_names}: only the height scan's points may differ, and "
            f"only {list(ADDABLE)} may be added at the end"
        )
    columns: list[int] = []
    for name, n_dst in dst_slices:
        if name in added:
            columns += [NEW] * n_dst
            continue
        at = observations.slice_of(src, "privileged", name)
        if name == "height_scan":
            points = _matching_points(observations.scan_points(src), observations.scan_points(dst))
            columns += [at.start + i for i in points]
        elif at.stop - at.start != n_dst:
            raise CheckpointError(f"has {at.stop - at.start} {name} columns, this run's env {n_dst}")
        else:
            columns += range(at.start, at.stop)
    return np.asarray(columns)


def _matching_points(src: np.ndarray, dst: np.ndarray) -> list[int]:
    """Index into `src` [n, 2] of each point of `dst` [m, 2]."""
    distance = np.abs(dst[:, None, :] - src[None, :, :]).max(axis=-1)  # [m, n]
    missing = dst[distance.min(axis=1) > POINT_TOLERANCE]
    if len(missing):
        raise CheckpointError(
            f"scans points {src.min(0).round(3).tolist()} .. {src.max(0).round(3).tolist()} on its grid; this run's "
            f"scan has {len(missing)} points not on it (e.g. {missing[0].round(3).tolist()}): choose "
            "--env.height-scan-x / -y whose points are the checkpoint's (same spacing, inside its range)"
        )
    return distance.argmin(axis=1).tolist()


def select_columns(
    params: networks.TeacherParams,
    columns: np.ndarray,
    proprio_size: int,
    new_stats: tuple[np.ndarray, np.ndarray] | None = None,
) -> networks.TeacherParams:
    """The teacher reading only the privileged-observation `columns` (subset_columns): its normalizer entries and
    its two first layers' input rows. The proprioceptive columns come first and stay as they are. NEW columns
    get zero input rows (the network computes what it did without them; PPO learns their use) and the mean and
    std `new_stats` gives them, one value per NEW column (default 0 and 1), counted as if observed all along: the
    running statistics would otherwise barely move them under the checkpoint's sample count."""
    columns = np.asarray(columns)
    if not np.array_equal(columns[:proprio_size], np.arange(proprio_size)):
        raise ValueError("the proprioceptive columns must map onto themselves")
    new = columns == NEW
    mean_new, std_new = new_stats if new_stats is not None else (np.zeros(new.sum()), np.ones(new.sum()))
    weights = params.network["params"]
    first = {
        "encoder": _cut_rows(weights["encoder"], columns[proprio_size:] - proprio_size, new[proprio_size:]),
        "critic": _cut_rows(weights["critic"], columns, new),
    }
    stats = params.normalizer
    count = float(stats.count.hi) * 2.0**32 + float(stats.count.lo)
    std_new = np.where(np.asarray(std_new) > 1e-6, std_new, 1.0)  # a constant column: normalized to 0 by its mean
    normalizer = stats.replace(
        mean=_take(stats.mean, columns, new, mean_new),
        std=_take(stats.std, columns, new, std_new),
        summed_variance=_take(stats.summed_variance, columns, new, std_new**2 * count),
    )
    return params.replace(network={**params.network, "params": {**weights, **first}}, normalizer=normalizer)


def _cut_rows(mlp: dict, rows: np.ndarray, new: np.ndarray) -> dict:
    """An MLP's weights with its first Dense layer reading only the input `rows`, zero rows where `new`."""
    dense = mlp["Dense_0"]
    return {**mlp, "Dense_0": {**dense, "kernel": _take(dense["kernel"], rows, new, 0.0)}}


def _take(x: jnp.ndarray, rows: np.ndarray, new: np.ndarray, fill: np.ndarray | float) -> jnp.ndarray:
    """x's leading-axis entries `rows`, float32, with `fill` where `new` (whose rows index nothing)."""
    out = np.asarray(x, np.float32)[np.where(new, 0, rows)]
    out[new] = fill
    return jnp.asarray(out)


def added_column_stats(dst: EnvConfig, columns: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mean and std of each NEW column under `dst`'s config: the delay is uniform over the whole physics steps of
    randomization.latency_s (one column, "latency", the only ADDABLE slice)."""
    n_new = int(np.sum(np.asarray(columns) == NEW))
    if n_new == 0:
        return np.zeros(0), np.zeros(0)
    dt = dst.physics.timestep
    steps = np.arange(round(dst.randomization.latency_s[0] / dt), round(dst.randomization.latency_s[1] / dt) + 1) * dt
    return np.full(n_new, steps.mean()), np.full(n_new, steps.std())
