"""How much of the teacher's lead over its blind student is look-ahead: the CPU suite with the teacher's height
scan cut to a reach, beside the unchanged teacher and the student, on the same episodes.

A teacher "with reach r" sees the scan points within r metres of its base along the heading (|x| <= r, every
column across it) as they are; every point further ahead or behind reads the mean of those near points, as if the
ground went on at the level under the robot (reach 0: every point reads 0, flat ground at the nominal height). The
rest of the privileged observation is untouched. The teacher was not trained that way, so its success with a short
reach is a floor on what a teacher of that reach could do. (It is a low one: cut to 0.3 m the default teacher scores
about what its student does, yet a teacher trained with that scan scores above the uncut one, and its students no
higher than before; benchmarks/RESULTS.md.)

Usage: python benchmarks/scan_reach.py [--teacher checkpoints/v2/teacher] [--student checkpoints/v2/student]
           [--reach 0.5 0.3 0] [--terrains stairs_up stairs_down obstacles] [--levels 3 5 7] [--split dev]
"""

from __future__ import annotations

import argparse
import functools
import pathlib
import sys

import numpy as np

sys.path[:0] = [str(pathlib.Path(__file__).parents[1])]  # the repo root (no install needed)

from envs.config import EnvConfig  # noqa: E402
from envs.observations import scan_points, slice_of  # noqa: E402


def scan_columns(cfg: EnvConfig, reach: float) -> tuple[np.ndarray, np.ndarray]:
    """(near, far): the privileged observation's height-scan columns within `reach` [m] along the heading and
    the others (reach 0: none near)."""
    s = slice_of(cfg, "privileged", "height_scan")
    columns = np.arange(s.start, s.stop)
    near = np.abs(scan_points(cfg)[:, 0]) <= reach if reach > 0 else np.zeros(len(columns), bool)
    return columns[near], columns[~near]


def cut_scan(privileged: np.ndarray, near: np.ndarray, far: np.ndarray) -> np.ndarray:
    """A copy of `privileged` [E, q] whose `far` columns read the mean of its `near` ones (0 when none is near)."""
    out = privileged.copy()
    out[:, far] = out[:, near].mean(axis=1, keepdims=True) if len(near) else 0.0
    return out


class ReachTeacher:
    """The teacher at `path` as an evaluation policy whose height scan is cut to `reach` (picklable through its
    factory, functools.partial(ReachTeacher, cfg, path, reach), for the suite's worker processes)."""

    def __init__(self, cfg: EnvConfig, path: str, reach: float) -> None:
        from teacher.checkpoint import TeacherEvalPolicy

        self.policy = TeacherEvalPolicy(path)
        self.near, self.far = scan_columns(cfg, reach)

    def __call__(self, obs: dict[str, np.ndarray], first: np.ndarray) -> np.ndarray:
        return self.policy({**obs, "privileged": cut_scan(obs["privileged"], self.near, self.far)}, first)


def main() -> None:
    from envs.terrain import TERRAIN_NAMES
    from evaluation import report
    from evaluation.run import EvalRun, evaluate
    from pipeline.policies import policy_factories

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--teacher", default="checkpoints/v2/teacher")  # (the 17-column scan there is to cut)
    parser.add_argument("--student", default="checkpoints/v2/student")
    parser.add_argument("--reach", nargs="+", type=float, default=[0.5, 0.3, 0.0], help="metres; 0: no scan")
    parser.add_argument(
        "--terrains", nargs="+", default=["stairs_up", "stairs_down", "obstacles"], choices=TERRAIN_NAMES
    )
    parser.add_argument("--levels", nargs="+", type=int, default=[3, 5, 7])
    parser.add_argument("--split", default="dev", choices=["dev", "test"])
    parser.add_argument("--out-dir", default="runs/scan_reach")
    args = parser.parse_args()
    if any(r < 0 for r in args.reach):
        raise SystemExit(f"--reach: metres >= 0 (0: no scan), got {args.reach}")
    cfg, loaded = policy_factories((args.teacher, args.student))
    teacher, student = loaded.values()
    factories = {"teacher": teacher}
    factories |= {f"teacher, reach {r:g} m": functools.partial(ReachTeacher, cfg, args.teacher, r) for r in args.reach}
    factories["student"] = student
    run = EvalRun(full=True, terrains=tuple(args.terrains), levels=tuple(args.levels), split=args.split,
                  out_dir=args.out_dir)  # fmt: skip
    try:
        _, paths, totals = evaluate(run, cfg, factories, table=False)
    except ValueError as e:  # (a bad --levels or --terrains value: the suite's own message)
        raise SystemExit(f"scan_reach: {e}") from None
    report.print_summary(totals)
    print(f"suite.json: {paths['json']}")


if __name__ == "__main__":
    main()
