"""Markdown tables from a `train.py eval` report (suite.json): success per terrain type for every policy, over
all levels and over levels <= 7, and each policy's success and progress as a fraction of a reference policy's.
`--misses` adds, per policy, where its unsuccessful episodes at levels <= 7 are: by terrain and command, how many
fell and what those that stayed up missed (evaluation.tally.misses: distance, with their progress / commanded
distance; turn, heading, drift).

Usage:
  python benchmarks/suite_table.py runs/eval/suite.json [--reference teacher] [--misses]
"""

from __future__ import annotations

import argparse
import json
import pathlib
import sys

sys.path[:0] = [str(pathlib.Path(__file__).parents[1])]  # the repo root (no install needed)

from evaluation.tally import misses  # noqa: E402


def pooled(rows: list[dict], key: str) -> float:
    n = sum(r["episodes"] for r in rows)
    return sum(r[key] * r["episodes"] for r in rows) / n if n else float("nan")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("suite", type=pathlib.Path)
    parser.add_argument("--reference", default="teacher", help="policy the others are compared with")
    parser.add_argument("--misses", action="store_true", help="tabulate the unsuccessful episodes at levels <= 7")
    args = parser.parse_args()
    report = json.loads(args.suite.read_text())
    rows = report["rows"]
    policies = list(dict.fromkeys(r["policy"] for r in rows))
    terrains = list(dict.fromkeys(r["terrain"] for r in rows))
    pick = lambda p, t=None, top=99: [  # noqa: E731
        r for r in rows if r["policy"] == p and (t is None or r["terrain"] == t) and r["level"] <= top
    ]
    print("success rate, levels <= 7 (all levels)\n")
    print("| terrain | " + " | ".join(policies) + " |")
    print("|---|" + "---|" * len(policies))
    for t in terrains + [None]:
        cells = [
            f"{pooled(pick(p, t, 7), 'success_rate'):.2f} ({pooled(pick(p, t), 'success_rate'):.2f})" for p in policies
        ]
        print(f"| {t or '**all**'} | " + " | ".join(cells) + " |")
    if args.reference in policies:
        ref = args.reference
        print(f"\nrelative to {ref} (all terrains and levels)\n")
        print("| policy | success | success / ref | progress [m] | progress / ref |")
        print("|---|---|---|---|---|")
        s_ref, p_ref = pooled(pick(ref), "success_rate"), pooled(pick(ref), "progress_m")
        for p in policies:
            s, prog = pooled(pick(p), "success_rate"), pooled(pick(p), "progress_m")
            print(f"| {p} | {s:.3f} | {s / s_ref:.1%} | {prog:.2f} | {prog / p_ref:.1%} |")
    if args.misses:
        for p, episodes in report["episodes"].items():
            print_misses(p, [e for e in episodes if e["level"] <= 7])


def missed(e: dict) -> tuple[str, ...]:
    """What episode `e` of a suite.json missed of its command (tally.misses)."""
    return misses(e["progress"], e["commanded"], e["yaw_turned"], e["yaw_commanded"], e["heading_error"], e["drift"])


def print_misses(policy: str, episodes: list[dict]) -> None:
    """Unsuccessful episodes by terrain and command: falls, and what those that stayed up missed (short ones with
    their distance fractions)."""
    print(f"\n{policy}: unsuccessful episodes at levels <= 7\n")
    print("| terrain | command | episodes | falls | up, short of the distance (progress / commanded) | up, other |")
    print("|---|---|---|---|---|---|")
    cells: dict[tuple[str, str], list[dict]] = {}
    for e in episodes:
        cells.setdefault((e["terrain"], e["command"]), []).append(e)
    for (terrain, command), eps in cells.items():
        falls = sum(e["fell"] for e in eps)
        up = [(e, missed(e)) for e in eps if not e["success"] and not e["fell"]]
        short = sorted(e["progress"] / e["commanded"] for e, m in up if "distance" in m)
        other = [part for _, m in up for part in m if part != "distance"]
        if falls or up:
            fractions = f"{len(short)} ({', '.join(f'{f:.2f}' for f in short)})" if short else "0"
            others = ", ".join(f"{part} {other.count(part)}" for part in dict.fromkeys(other)) or "-"
            print(f"| {terrain} | {command} | {len(eps)} | {falls} | {fractions} | {others} |")


if __name__ == "__main__":
    main()
