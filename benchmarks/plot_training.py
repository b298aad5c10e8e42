"""Training curves of a teacher run from its metrics.csv: episode return, fall rate and mean terrain level
against env steps.

Usage:
  python benchmarks/plot_training.py runs/teacher/metrics.csv checkpoints/teacher/training.png
"""

from __future__ import annotations

import argparse
import csv
import pathlib

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

PANELS = (
    ("episode/return", "episode return"),
    ("episode/fell", "fraction of episodes ending in a fall"),
    ("curriculum/mean_level", "mean terrain level (0-9)"),
)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("metrics", type=pathlib.Path)
    parser.add_argument("out", type=pathlib.Path)
    args = parser.parse_args()
    with open(args.metrics, newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows:
        raise SystemExit(f"{args.metrics} has no rows")
    steps = [float(r["env_steps"]) / 1e6 for r in rows]
    fig, axes = plt.subplots(1, len(PANELS), figsize=(4 * len(PANELS), 3))
    for ax, (key, title) in zip(axes, PANELS):
        ax.plot(steps, [float(r[key]) if r.get(key) else float("nan") for r in rows])
        ax.set_title(title, fontsize=10)
        ax.set_xlabel("env steps [M]")
        ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(args.out, dpi=110)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
