"""Choose the MJX timestep and solver budget by the settling test (envs/settling.py), on the CPU.

For each candidate (timestep, Newton iterations, line-search iterations) the robot is dropped on every terrain
type in MJX and compared with the C MuJoCo reference (float64, 1 ms, 100 iterations): final trunk height and
position error, and the highest point reached after the drop (a bounce shows up there). The default
`PhysicsConfig` is the cheapest candidate that passes everywhere; tests/envs/test_physics.py keeps it passing.

Usage: python benchmarks/physics_settings.py [--search] [--candidates 0.01,2,4 ...] [--knee-condim 1]
       [--max-contact-points 8]
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np

import envs
from envs import settling

CANDIDATES = ((0.004, 1, 5), (0.004, 2, 4), (0.004, 4, 6), (0.005, 1, 5), (0.005, 2, 4), (0.005, 4, 6))
TOL_Z, TOL_XY, TOL_BOUNCE = 0.01, 0.02, 0.01  # [m], gentle drops
HARD_TOL_Z, HARD_TOL_XY = 0.002, 0.02  # [m], hard drops


def compare(cfg: envs.EnvConfig, cases: tuple, refs: list, drop: float) -> dict:
    """MJX vs reference for a set of cases: errors [mm] and bounce."""
    out = settling.mjx_drops(cfg, cases, drop_height=drop)
    dz = np.array([out["qpos"][i, 2] - r["qpos"][2] for i, r in enumerate(refs)])
    dxy = np.array([np.linalg.norm(out["qpos"][i, :2] - r["qpos"][:2]) for i, r in enumerate(refs)])
    return {"dz": dz, "dxy": dxy, "bounce": out["zmax"] - out["z0"], "finite": bool(np.isfinite(out["qpos"]).all())}


def search(cfg: envs.EnvConfig) -> None:
    """Print, per case, whether the passive robot rests upright in the reference (to pick CASES)."""
    for case in settling.CASES:
        r = settling.reference(cfg, case)
        q = r["qpos"]
        up = 1 - 2 * (q[4] ** 2 + q[5] ** 2)
        moved = float(np.linalg.norm(q[:2] - [case.x, case.y]))
        print(f"{case.terrain.name:12s} up={up:.3f} speed={float(r['speed']):.4f} moved={moved:.4f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--search", action="store_true", help="check the reference cases only")
    parser.add_argument(
        "--candidates",
        nargs="+",
        default=None,
        metavar="TS,IT,LS",
        help="settings to test instead of the default list, e.g. 0.01,2,4 (timestep, iterations, ls_iterations)",
    )
    parser.add_argument("--knee-condim", type=int, default=None, help="physics.knee_condim (default: the config's)")
    parser.add_argument(
        "--max-contact-points",
        type=int,
        default=None,
        help="physics.max_contact_points (MJX only; default: the config's)",
    )
    args = parser.parse_args()
    try:
        candidates = [(float(ts), int(it), int(ls)) for ts, it, ls in (c.split(",") for c in args.candidates or [])]
    except ValueError:
        raise SystemExit(f"--candidates: expected TS,IT,LS triples such as 0.01,2,4, got {args.candidates}") from None
    base = envs.rough()
    if args.knee_condim is not None:
        base = dataclasses.replace(base, physics=dataclasses.replace(base.physics, knee_condim=args.knee_condim))
    if args.max_contact_points is not None:
        # C MuJoCo ignores it, so the references are unchanged; only the MJX side is capped.
        p = dataclasses.replace(base.physics, max_contact_points=args.max_contact_points)
        base = dataclasses.replace(base, physics=p)
    if args.search:
        search(base)
        return
    refs = [settling.reference(base, c) for c in settling.CASES]
    hard = settling.HARD_CASES
    hard_refs = [settling.reference(base, c, drop_height=settling.HARD_DROP_HEIGHT) for c in hard]
    print(
        "| timestep [s] | iterations | ls_iterations | gentle: max dz, dxy, bounce [mm] "
        "| hard: max dz, dxy [mm] | pass |"
    )
    print("|---|---|---|---|---|---|")
    for ts, it, ls in candidates or CANDIDATES:
        cfg = dataclasses.replace(
            base, physics=dataclasses.replace(base.physics, timestep=ts, iterations=it, ls_iterations=ls)
        )
        g = compare(cfg, settling.CASES, refs, settling.DROP_HEIGHT)
        h = compare(cfg, hard, hard_refs, settling.HARD_DROP_HEIGHT)
        ok = (
            g["finite"]
            and h["finite"]
            and np.abs(g["dz"]).max() < TOL_Z
            and g["dxy"].max() < TOL_XY
            and g["bounce"].max() < TOL_BOUNCE
            and np.abs(h["dz"]).max() < HARD_TOL_Z
            and h["dxy"].max() < HARD_TOL_XY
        )
        mm = lambda x: f"{1e3 * float(np.abs(x).max()):.1f}"  # noqa: E731
        print(
            f"| {ts} | {it} | {ls} | {mm(g['dz'])}, {mm(g['dxy'])}, {mm(np.maximum(g['bounce'], 0.0))} "
            f"| {mm(h['dz'])}, {mm(h['dxy'])} | {'yes' if ok else 'no'} |",
            flush=True,
        )


if __name__ == "__main__":
    main()
