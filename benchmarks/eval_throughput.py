"""CPU evaluation speed, end to end: whole `train.py eval` commands timed by the wall clock, as a user meets them.

For each suite (default, full) it runs `python train.py eval --policy P1 P2 P3 [--full] --workers W` in a fresh
process (imports, checkpoint loading, compiling, map generation and every episode included) and reports the wall
time, the simulated seconds of all episodes (from suite.json), x real time per core (simulated / (wall x cores)),
and the speed-up from 1 to 2 workers. Targets: the full suite for three policies >= 50x real time per core, the
default suite for three policies <= 15 s, >= 1.8x from 1 to 2 workers.

Usage: python benchmarks/eval_throughput.py [--policy checkpoints/teacher checkpoints/student checkpoints/bc]
       [--suites default full] [--workers 1 2] [--split dev]
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import subprocess
import sys
import tempfile
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]


def measure(policies: list[str], suite: str, workers: int, split: str, cache: str) -> dict:
    with tempfile.TemporaryDirectory() as out:
        argv = [sys.executable, str(ROOT / "train.py"), "eval", "--policy", *policies, "--workers", str(workers)]
        argv += ["--split", split, "--out-dir", out, "--compile-cache", cache] + (["--full"] if suite == "full" else [])
        env = {k: v for k, v in os.environ.items() if k != "JAX_COMPILATION_CACHE_DIR"}
        t0 = time.perf_counter()
        subprocess.run(argv, check=True, stdout=subprocess.DEVNULL, env={**env, "JAX_PLATFORMS": "cpu"})
        wall = time.perf_counter() - t0
        episodes = json.loads((pathlib.Path(out) / "suite.json").read_text())["episodes"]
    simulated = sum(e["duration_s"] for eps in episodes.values() for e in eps)
    cores = os.cpu_count() or 1
    row = {
        "suite": suite,
        "policies": len(policies),
        "workers": workers,
        "compile_cache": "warm" if cache else "off",
        "episodes": sum(len(eps) for eps in episodes.values()),
        "simulated_s": round(simulated, 1),
        "wall_s": round(wall, 1),
        "x_real_time_per_core": round(simulated / (wall * cores), 1),
    }
    print(json.dumps(row), flush=True)
    return row


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--policy", nargs="+", default=[f"checkpoints/{p}" for p in ("teacher", "student", "bc")])
    parser.add_argument("--suites", nargs="+", default=["default", "full"], choices=["default", "full"])
    parser.add_argument("--workers", nargs="+", type=int, default=[1, 2])
    parser.add_argument("--split", default="dev", choices=["dev", "test"])
    parser.add_argument("--cache", nargs="+", default=["off", "warm"], choices=["off", "warm"],
                        help="eval's compile cache: off, or warm (filled by a run before)")  # fmt: skip
    args = parser.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as cache_dir:
        for mode in args.cache:
            if mode == "warm":  # one untimed run fills the cache
                measure(args.policy, "default", 2, args.split, cache_dir)
            cache = cache_dir if mode == "warm" else ""
            rows += [measure(args.policy, s, w, args.split, cache) for s in args.suites for w in args.workers]
    print(
        f"\n{os.cpu_count()} cores\n| suite | policies | workers | compile cache | episodes | simulated [s] | wall [s] "
        "| x real time per core | speed-up over 1 worker |\n|---|---|---|---|---|---|---|---|---|"
    )
    for r in rows:
        like = [o for o in rows if o["suite"] == r["suite"] and o["compile_cache"] == r["compile_cache"]]
        one = next((o for o in like if o["workers"] == 1), None)
        speedup = f"{one['wall_s'] / r['wall_s']:.2f}x" if one else "-"
        print(
            f"| {r['suite']} | {r['policies']} | {r['workers']} | {r['compile_cache']} | {r['episodes']} "
            f"| {r['simulated_s']} | {r['wall_s']} | {r['x_real_time_per_core']} | {speedup} |"
        )


if __name__ == "__main__":
    main()
