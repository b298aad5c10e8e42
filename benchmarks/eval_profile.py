"""Where one evaluation process's time goes: the default suite for the top-level trio in this process (one worker),
its wall-clock split into C MuJoCo's physics (`mujoco.mj_step`), each policy's calls, and the rest (the twin's
NumPy and Python, the tally, start-up and compiling).

The physics and the policies' arithmetic are the measuring instrument's (the twin's physics must not change, and a
policy call's rows stay POLICY_BATCH so that an episode's result is its own), so their sum, split over the workers,
is a floor under any `train.py eval` of the same episodes on this machine.

Usage: JAX_PLATFORMS=cpu python benchmarks/eval_profile.py [--policy P ...] [--split test] [--full]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import pathlib
import sys
import tempfile
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT)]  # the repo root (no install needed)


@dataclasses.dataclass
class Clock:
    """Seconds and calls spent inside wrapped callables."""

    seconds: float = 0.0
    calls: int = 0

    def wrap(self, fn):  # noqa: ANN001, ANN201
        def timed(*args, **kwargs):  # noqa: ANN002, ANN003, ANN202
            t = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                self.seconds += time.perf_counter() - t
                self.calls += 1

        return timed


class TimedFactory:
    """A policy factory whose policies' calls (until their actions are on the host) count on `clock`."""

    def __init__(self, factory, clock: Clock) -> None:  # noqa: ANN001
        self.factory, self.clock = factory, clock

    def __call__(self):  # noqa: ANN204
        import numpy as np

        policy = self.factory()
        return self.clock.wrap(lambda obs, first: np.asarray(policy(obs, first)))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    trio = [str(ROOT / "checkpoints" / p) for p in ("teacher", "student", "bc")]
    parser.add_argument("--policy", nargs="+", default=trio)
    parser.add_argument("--split", default="test", choices=("dev", "test"))
    parser.add_argument("--full", action="store_true")
    args = parser.parse_args()
    t0 = time.perf_counter()
    import mujoco

    from evaluation.run import EvalRun, evaluate
    from pipeline.policies import policy_factories

    physics = Clock()
    mujoco.mj_step = physics.wrap(mujoco.mj_step)  # the twin calls it through the module
    env_cfg, factories = policy_factories(tuple(args.policy))
    clocks = {name: Clock() for name in factories}
    timed = {name: TimedFactory(f, clocks[name]) for name, f in factories.items()}
    with tempfile.TemporaryDirectory() as out:
        run = EvalRun(policy=tuple(args.policy), split=args.split, full=args.full, workers=1, out_dir=out,
                      compile_cache="")  # fmt: skip
        evaluate(run, env_cfg, timed, table=False, workers=1)
    wall = time.perf_counter() - t0
    parts = {"mj_step": physics, **{f"policy {name}": c for name, c in clocks.items()}}
    row = {"wall_s": round(wall, 2), **{k: {"s": round(c.seconds, 2), "calls": c.calls} for k, c in parts.items()}}
    row["rest_s"] = round(wall - sum(c.seconds for c in parts.values()), 2)
    print(json.dumps(row, indent=1))


if __name__ == "__main__":
    main()
