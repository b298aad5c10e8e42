"""Statistics of the suite: intervals, and one row per policy x terrain x level."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from envs.terrain import TERRAIN_NAMES
from evaluation.tally import MISSES, EpisodeResult, misses


def wilson_interval(successes: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """95% Wilson score interval of a binomial proportion (well-behaved at 0 and n, unlike the normal one)."""
    if n == 0:
        return (0.0, 1.0)
    p = successes / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return (max(0.0, centre - half), min(1.0, centre + half))


def mean_interval(values: Sequence[float], z: float = 1.96) -> tuple[float, float, float]:
    """Mean and its normal-approximation 95% interval (NaNs ignored)."""
    v = np.asarray([x for x in values if math.isfinite(x)], np.float64)
    if v.size == 0:
        return (float("nan"),) * 3
    m = float(v.mean())
    half = z * float(v.std(ddof=1)) / math.sqrt(v.size) if v.size > 1 else float("nan")
    return m, m - half, m + half


def aggregate(policy: str, results: Sequence[EpisodeResult]) -> list[dict[str, Any]]:
    """One row per (terrain, level): success rate with its interval, mean progress with its interval, etc."""
    groups: dict[tuple[str, int], list[EpisodeResult]] = {}
    for r in results:
        groups.setdefault((r.terrain, r.level), []).append(r)
    rows = []
    for (terrain, level), rs in sorted(groups.items(), key=lambda kv: (terrain_order(kv[0][0]), kv[0][1])):
        wins = sum(r.success for r in rs)
        lo, hi = wilson_interval(wins, len(rs))
        prog, prog_lo, prog_hi = mean_interval([r.progress for r in rs])
        rows.append(
            {
                "policy": policy,
                "terrain": terrain,
                "level": level,
                "episodes": len(rs),
                "success_rate": wins / len(rs),
                "success_lo": lo,
                "success_hi": hi,
                "progress_m": prog,
                "progress_lo": prog_lo,
                "progress_hi": prog_hi,
                "falls": sum(r.fell for r in rs),
                "lin_vel_error": float(np.mean([r.lin_vel_error for r in rs])),
                "yaw_rate_error": float(np.mean([r.yaw_rate_error for r in rs])),
                "heading_error": mean_interval([r.heading_error for r in rs])[0],
                "mean_abs_torque": float(np.mean([r.mean_abs_torque for r in rs])),
                "cost_of_transport": mean_interval([r.cost_of_transport for r in rs])[0],
            }
        )
    return rows


def terrain_order(name: str) -> int:
    return TERRAIN_NAMES.index(name) if name in TERRAIN_NAMES else len(TERRAIN_NAMES)


def overall(policy: str, results: Sequence[EpisodeResult]) -> dict[str, Any]:
    """One row for a policy over all its episodes: success rate with its interval, mean progress, falls, and the
    success rate of each command class."""
    wins = sum(r.success for r in results)
    lo, hi = wilson_interval(wins, len(results))
    return {
        "policy": policy,
        "episodes": len(results),
        "success_rate": wins / max(len(results), 1),
        "success_lo": lo,
        "success_hi": hi,
        "progress_m": mean_interval([r.progress for r in results])[0],
        "falls": sum(r.fell for r in results),
        "by_command": {
            c: float(np.mean([r.success for r in results if r.command == c]))
            for c in dict.fromkeys(r.command for r in results)
        },
        "misses": missed_parts(results),
    }


def missed_parts(results: Sequence[EpisodeResult]) -> dict[str, int]:
    """How many episodes that did not fall missed each part of their command (tally.MISSES; an episode can miss
    several): why a policy fails where it stays up, e.g. sidestepping too slowly for the distance."""
    missed = [
        misses(r.progress, r.commanded, r.yaw_turned, r.yaw_commanded, r.heading_error, r.drift)
        for r in results
        if not r.fell
    ]
    return {part: sum(part in m for m in missed) for part in MISSES}
