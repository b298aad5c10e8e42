"""Reports of the suite: suite.json, suite.csv, success.png, and the console table and summary."""

from __future__ import annotations

import dataclasses
import math
from typing import Any

from common.metrics import write_csv
from evaluation.stats import terrain_order
from evaluation.tally import EpisodeResult


def write_report(
    rows: list[dict[str, Any]],
    results: dict[str, list[EpisodeResult]],
    out_dir: str,
    gap: list[dict[str, Any]] | None = None,
    totals: list[dict[str, Any]] | None = None,
) -> dict[str, str]:
    """suite.json (rows + every episode [+ the sim-to-sim gap]), suite.csv (rows), success.png and, with a
    gap, sim2sim.csv; returns their paths."""
    import json
    import pathlib

    out = pathlib.Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = {"json": str(out / "suite.json"), "csv": str(out / "suite.csv"), "png": str(out / "success.png")}
    episodes = {p: [dataclasses.asdict(r) for r in rs] for p, rs in results.items()}
    report: dict[str, Any] = {"totals": totals or [], "rows": rows, "episodes": episodes}
    if gap:
        report["sim2sim"] = gap
        paths["sim2sim"] = str(out / "sim2sim.csv")
        write_csv(paths["sim2sim"], gap)
    with open(paths["json"], "w") as f:
        json.dump(report, f, indent=1, default=float)
    write_csv(paths["csv"], rows)
    plot_success(rows, paths["png"])
    return paths


def plot_success(rows: list[dict[str, Any]], path: str) -> None:
    """Success rate vs difficulty, one panel per terrain type, one line per policy (with 95% intervals)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    terrains = sorted({r["terrain"] for r in rows}, key=terrain_order)
    policies = list(dict.fromkeys(r["policy"] for r in rows))
    cols = min(4, len(terrains))
    nrows = math.ceil(len(terrains) / cols)
    fig, axes = plt.subplots(nrows, cols, figsize=(3.2 * cols, 2.6 * nrows), squeeze=False, sharey=True)
    for ax, terrain in zip(axes.flat, terrains):
        for policy in policies:
            sel = sorted(
                (r for r in rows if r["terrain"] == terrain and r["policy"] == policy), key=lambda r: r["level"]
            )
            x = [r["level"] for r in sel]
            y = [r["success_rate"] for r in sel]
            err = [
                [r["success_rate"] - r["success_lo"] for r in sel],
                [r["success_hi"] - r["success_rate"] for r in sel],
            ]
            ax.errorbar(x, y, yerr=err, marker="o", capsize=3, label=policy)
        ax.set_title(terrain)
        ax.set_xlabel("level")
        ax.set_ylim(-0.05, 1.05)
    for ax in axes.flat[len(terrains) :]:
        ax.axis("off")
    axes[0, 0].set_ylabel("success rate")
    axes[0, 0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def print_table(rows: list[dict[str, Any]]) -> None:
    """The rows as a rich table in the terminal."""
    from rich.console import Console
    from rich.table import Table

    table = Table(
        "policy",
        "terrain",
        "level",
        "n",
        "success [95% CI]",
        "progress [m]",
        "falls",
        "v err [m/s]",
        "CoT",
        title="CPU evaluation (C MuJoCo)",
    )
    for r in rows:
        table.add_row(
            r["policy"],
            r["terrain"],
            str(r["level"]),
            str(r["episodes"]),
            f"{r['success_rate']:.2f} [{r['success_lo']:.2f}, {r['success_hi']:.2f}]",
            f"{r['progress_m']:.2f}",
            str(r["falls"]),
            f"{r['lin_vel_error']:.2f}",
            f"{r['cost_of_transport']:.2f}" if math.isfinite(r["cost_of_transport"]) else "-",
        )
    Console(width=max(Console().width, 130)).print(table)


def print_summary(totals: list[dict[str, Any]]) -> None:
    """One line per policy over all its episodes (stats.overall rows): success, progress, falls, what the episodes
    that stayed up missed, and the success of each command class when there are several."""
    width = max(len(t["policy"]) for t in totals)
    for t in totals:
        commands = t.get("by_command", {})
        per_command = "  " + " ".join(f"{c} {v:.2f}" for c, v in commands.items()) if len(commands) > 1 else ""
        missed = ", ".join(f"{part} {n}" for part, n in t.get("misses", {}).items() if n)
        print(
            f"{t['policy']:<{width}}  success {t['success_rate']:.3f} [{t['success_lo']:.2f}, {t['success_hi']:.2f}]"
            f"  progress {t['progress_m']:.2f} m  falls {t['falls']}/{t['episodes']}"
            f"{f' (up but missed: {missed})' if missed else ''}{per_command}"
        )
