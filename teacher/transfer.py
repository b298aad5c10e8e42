"""A teacher's weights for an env whose height scan is a subset of the one it was trained with (`--init-from`).

A teacher reads its privileged observation through two first layers (the latent encoder's, on the part after the
proprioception, and the critic's, on all of it) and the normalizer's per-column statistics. For an observation
that keeps every slice but samples fewer scan points, each kept column keeps its row of those layers and its
statistics, and the dropped ones are cut out: the cut network computes what the full one did with every dropped
point at its running mean (normalized 0). PPO then fine-tunes it, e.g. a teacher that sees only the ground near
its body (`--env.height-scan-x -0.3 0.3 7`: the shipped teacher).

Written by hand: flax has no row surgery of a trained layer, and the points are matched by position, which only
this project's scan grid defines.
"""

from __future__ import annotations

import numpy as np

from common.errors import CheckpointError
from envs import observations
from envs.config import EnvConfig
from teacher import networks

POINT_TOLERANCE = 1e-4  # [m] two scan points are one where their offsets agree to this


def subset_columns(src: EnvConfig, dst: EnvConfig) -> np.ndarray:
    """For each column of `dst`'s privileged observation, its column in `src`'s: the same slices in the same order
    and sizes except the height scan, whose points must all be among `src`'s (matched by their offsets)."""
    src_slices, dst_slices = observations.layout(src)["privileged"], observations.layout(dst)["privileged"]
    if [n for n, _ in src_slices] != [n for n, _ in dst_slices]:
        raise CheckpointError(
            f"observes {[n for n, _ in src_slices]}, this run's env {[n for n, _ in dst_slices]}: only the height "
            "scan's points may differ"
        )
    columns: list[int] = []
    for name, n_dst in dst_slices:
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


def select_columns(params: networks.TeacherParams, columns: np.ndarray, proprio_size: int) -> networks.TeacherParams:
    """The teacher reading only the privileged-observation `columns` (subset_columns): its normalizer entries and
    its two first layers' input rows. The proprioceptive columns come first and stay as they are."""
    if not np.array_equal(columns[:proprio_size], np.arange(proprio_size)):
        raise ValueError("the proprioceptive columns must map onto themselves")
    weights = params.network["params"]
    encoder_rows = columns[proprio_size:] - proprio_size
    first = {
        "encoder": _cut_rows(weights["encoder"], encoder_rows),
        "critic": _cut_rows(weights["critic"], columns),
    }
    stats = params.normalizer
    normalizer = stats.replace(
        mean=stats.mean[columns], std=stats.std[columns], summed_variance=stats.summed_variance[columns]
    )
    return params.replace(network={**params.network, "params": {**weights, **first}}, normalizer=normalizer)


def _cut_rows(mlp: dict, rows: np.ndarray) -> dict:
    """An MLP's weights with its first Dense layer reading only the input `rows`."""
    dense = mlp["Dense_0"]
    return {**mlp, "Dense_0": {**dense, "kernel": dense["kernel"][rows]}}
