"""Markdown tables from a `train.py eval` report (suite.json): success per terrain type for every policy, over
all levels and over levels <= 7, and each policy's success and progress as a fraction of a reference policy's.

Usage:
  python benchmarks/suite_table.py runs/eval/suite.json [--reference teacher]
"""

from __future__ import annotations

import argparse
import json
import pathlib


def pooled(rows: list[dict], key: str) -> float:
    n = sum(r["episodes"] for r in rows)
    return sum(r[key] * r["episodes"] for r in rows) / n if n else float("nan")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("suite", type=pathlib.Path)
    parser.add_argument("--reference", default="teacher", help="policy the others are compared with")
    args = parser.parse_args()
    rows = json.loads(args.suite.read_text())["rows"]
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


if __name__ == "__main__":
    main()
