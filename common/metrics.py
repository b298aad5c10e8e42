"""Metric logging: one CSV writer and TensorBoard, and the per-rollout summary every trainer logs.

`MetricsLog` appends a row per logged update (the teacher); `write_csv` rewrites a whole table atomically (the
student, whose earlier rows gain their scores later, and the evaluation reports).
"""

from __future__ import annotations

import csv
import pathlib
from collections.abc import Sequence
from typing import Any

import jax
import jax.numpy as jnp


def floats(tree: dict[str, Any]) -> dict[str, float]:
    """A flat dict of scalars (device arrays included) as Python floats, for logs and JSON."""
    return {k: float(v) for k, v in tree.items()}


def write_csv(path: str | pathlib.Path, rows: Sequence[dict[str, Any]]) -> None:
    """Write `rows` as a CSV with the union of their keys as columns (first-seen order), atomically."""
    path = pathlib.Path(path)
    columns = list(dict.fromkeys(k for r in rows for k in r))
    tmp = path.with_name(f".{path.name}.tmp")
    with open(tmp, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=columns)
        w.writeheader()
        w.writerows(rows)
    tmp.replace(path)


class MetricsLog:
    """CSV (one row per logged update, columns fixed by the first row) and TensorBoard, side by side.

    On resume, rows and events logged after the checkpoint the run resumes from are dropped (CSV) or hidden
    (TensorBoard's purge_step): the resumed run logs those updates again."""

    def __init__(self, run_dir: pathlib.Path, resume: bool, last_update: int = 0, last_steps: int = 0) -> None:
        from tensorboardX import SummaryWriter

        self.csv_path = pathlib.Path(run_dir) / "metrics.csv"
        self.columns: list[str] | None = None
        if resume and self.csv_path.is_file():
            with open(self.csv_path, newline="") as f:
                rows = list(csv.reader(f))
            self.columns = rows[0] if rows else None
            if self.columns and "update" in self.columns:
                kept = self._rows_up_to(rows, self.columns.index("update"), last_update)
                if len(kept) < len(rows) - 1:
                    tmp = self.csv_path.with_name(f".{self.csv_path.name}.tmp")
                    with open(tmp, "w", newline="") as f:
                        csv.writer(f).writerows([self.columns, *kept])
                    tmp.replace(self.csv_path)
        elif self.csv_path.exists():
            self.csv_path.unlink()
        self.tb = SummaryWriter(str(pathlib.Path(run_dir) / "tb"), purge_step=last_steps + 1 if resume else None)

    @staticmethod
    def _rows_up_to(rows: list[list[str]], u: int, last_update: int) -> list[list[str]]:
        """The data rows of updates <= last_update, the last row of each update (an earlier stopped run's
        repeats are dropped); rows cut short by a kill mid-append are skipped."""
        by_update: dict[float, list[str]] = {}
        for r in rows[1:]:
            try:
                update = float(r[u])
            except (IndexError, ValueError):
                continue
            if update <= last_update and len(r) == len(rows[0]):
                by_update[update] = r
        return sorted(by_update.values(), key=lambda r: float(r[u]))

    def write(self, row: dict[str, float]) -> None:
        """Append one row (its `env_steps` is TensorBoard's step)."""
        if self.columns is None:
            self.columns = list(row)
            with open(self.csv_path, "w", newline="") as f:
                csv.writer(f).writerow(self.columns)
        with open(self.csv_path, "a", newline="") as f:
            csv.writer(f).writerow([row.get(c, "") for c in self.columns])
        step = int(row["env_steps"])
        for k, v in row.items():
            if k != "env_steps":
                self.tb.add_scalar(k, v, step)
        self.tb.flush()


def summarize_rollout(metrics: dict[str, jax.Array], dones: jax.Array, rewards: jax.Array) -> dict[str, jax.Array]:
    """Per-step metrics averaged over [T, B]; `episode/*` metrics averaged over the episodes that ended."""
    n_done = jnp.sum(dones)
    out = {"env/reward_per_step": jnp.mean(rewards), "env/episodes": n_done}
    for k, v in metrics.items():
        if k.startswith("episode/"):
            out[k] = jnp.sum(v * dones) / jnp.maximum(n_done, 1.0)
        else:
            out[k] = jnp.mean(v)
    return out
