"""rsl_rl's PPO as a teacher peer: its own OnPolicyRunner, unchanged, trains a privileged teacher on this env (the
shipped teacher's env config: rough terrain mix with its curriculum) with legged_gym's rough-terrain settings
(peers.rsl_runs.ppo: 4096 envs x 24 steps per iteration, 1500 iterations = 147M env steps, our teacher's budget).

A run is a chain of calls of at most --minutes each: every --chunk iterations the runner's checkpoint (weights,
optimizer, iteration) and each env's terrain type and level are written atomically, so a call cut off loses at most
one chunk and the next call (the same --run-dir) resumes with its curriculum. Each chunk appends a row to
RUN_DIR/metrics.csv (iteration, env steps, training seconds over all calls with the compiling each call's first
iteration does, that compiling, env-steps/s of the chunk, rollout share, mean terrain level, mean episode return)
and at the end of a call the policy goes through rsl_rl's ONNX exporter to RUN_DIR/policy.onnx, which the CPU
suite scores:

Usage (GPU):  python3 benchmarks/rsl_ppo.py --run-dir runs/rsl_ppo --minutes 8
    then:     python train.py eval --policy runs/rsl_ppo/policy.onnx --full --split test
CPU check:    python benchmarks/rsl_ppo.py --run-dir /tmp/rsl_ppo --tiny
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import pathlib
import statistics
import sys
import time

sys.path[:0] = [str(pathlib.Path(__file__).parents[1])]  # the repo root (no install needed)

FIELDS = ("iteration", "env_steps", "train_s", "compile_s", "env_steps_per_s", "rollout_share", "mean_level",
          "mean_return")  # fmt: skip


def env_config(tiny: bool):
    """The shipped teacher's env (the rough mix and its curriculum); --tiny: the smoke sizes."""
    import envs
    from teacher.config import TeacherRun

    cfg = TeacherRun().env
    return envs.smoke(cfg) if tiny else cfg


def save(runner, vec_env, run_dir: pathlib.Path, train_s: float) -> None:
    """The envs' terrain, then the runner's checkpoint, each replaced atomically (a cut-off write leaves the last;
    a checkpoint always has a terrain file beside it)."""
    import numpy as np

    types, levels = (x.cpu().numpy() for x in vec_env.terrain())
    with open(run_dir / "terrain.npz.tmp", "wb") as f:
        np.savez(f, terrain_type=types, level=levels)
    os.replace(run_dir / "terrain.npz.tmp", run_dir / "terrain.npz")
    tmp = run_dir / "model.pt.tmp"
    runner.save(str(tmp), infos={"train_s": train_s})
    os.replace(tmp, run_dir / "model.pt")


def resume(runner, vec_env, run_dir: pathlib.Path, seed: int) -> float:
    """Load RUN_DIR's checkpoint and terrain if there is one; the training seconds it had taken (0: a new run)."""
    import numpy as np
    import torch

    if not (run_dir / "model.pt").is_file():
        return 0.0
    try:
        infos = runner.load(str(run_dir / "model.pt"))
        terrain = np.load(run_dir / "terrain.npz")
    except Exception as e:  # a truncated or foreign file: torch's and NumPy's errors name neither the run nor the fix
        raise SystemExit(f"{run_dir}: cannot resume ({type(e).__name__}: {e}); use a new --run-dir") from e
    if terrain["level"].shape != (vec_env.num_envs,):
        raise SystemExit(f"{run_dir}: saved with {terrain['level'].shape[0]} envs; resume with that --num-envs")
    # a fresh seed per resumption, or every call would replay the same episodes
    vec_env.restart_on(torch.as_tensor(terrain["terrain_type"]), torch.as_tensor(terrain["level"]),
                       seed + runner.current_learning_iteration)  # fmt: skip
    print(f"resumed {run_dir} at iteration {runner.current_learning_iteration}", flush=True)
    return float((infos or {}).get("train_s", 0.0))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--run-dir", default="runs/rsl_ppo")
    parser.add_argument("--minutes", type=float, default=8.0, help="wall-clock of this call (then it checkpoints)")
    parser.add_argument("--iterations", type=int, help="of the whole run (default: legged_gym rough's 1500)")
    parser.add_argument("--chunk", type=int, default=25, help="iterations between checkpoints")
    parser.add_argument("--num-envs", type=int, default=4096)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--tiny", action="store_true", help="8 envs, 4-step rollouts, 1-iteration chunks: a CPU check")
    args = parser.parse_args()
    if args.tiny:
        args.num_envs, args.chunk = 8, 1
    args.iterations = args.iterations or (2 if args.tiny else 1500)

    import torch
    from rsl_rl.runners import OnPolicyRunner

    from peers import rsl_runs
    from peers.rsl_env import RslVecEnv

    t_call = time.perf_counter()
    run_dir = pathlib.Path(args.run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    cfg = env_config(args.tiny)
    torch.manual_seed(args.seed)
    vec_env = RslVecEnv(cfg, args.num_envs, seed=args.seed)
    train_cfg = {**rsl_runs.ppo(num_steps_per_env=4 if args.tiny else 24), "seed": args.seed}
    device = "cuda:0" if vec_env.device.startswith("cuda") else "cpu"
    runner = OnPolicyRunner(vec_env, train_cfg, log_dir=str(run_dir / "log"), device=device)
    train_s = resume(runner, vec_env, run_dir, args.seed)
    first = runner.current_learning_iteration is None
    steps_per_it = args.num_envs * train_cfg["num_steps_per_env"]
    times = rsl_runs.iteration_times(runner)
    new_file = not (run_dir / "metrics.csv").is_file()
    with open(run_dir / "metrics.csv", "a", newline="") as f:
        writer = csv.DictWriter(f, FIELDS)
        if new_file:
            writer.writeheader()
        while True:
            done = 0 if first else runner.current_learning_iteration + 1
            chunk = min(args.chunk, args.iterations - done)
            chunk_s = sum(map(sum, times[-args.chunk :])) if times else 0.0  # the last chunk's, to stop in time
            if chunk <= 0 or time.perf_counter() - t_call + 1.5 * chunk_s > args.minutes * 60:
                break
            starting = not times  # this call's first chunk: its first iteration compiles the env's step
            del times[:]
            # spread the first episodes' ends over the episode length, as legged_gym does (a new run only)
            runner.learn(chunk, init_at_random_ep_len=first)
            first = False
            rollout_s, learn_s = (sum(t[i] for t in times) for i in (0, 1))
            per_it = [sum(t) for t in times]
            compile_s = per_it[0] - statistics.median(per_it[1:]) if starting and len(per_it) > 1 else 0.0
            train_s += rollout_s + learn_s
            save(runner, vec_env, run_dir, train_s)
            returns = list(runner.logger.step_buffers.get("Training/mean_reward", ()))  # episode returns
            writer.writerow({
                "iteration": runner.current_learning_iteration + 1,
                "env_steps": (runner.current_learning_iteration + 1) * steps_per_it,
                "train_s": round(train_s, 2),  # compiling included: compile_s of each call's first chunk
                "compile_s": round(compile_s, 2),
                "env_steps_per_s": round(chunk * steps_per_it / (rollout_s + learn_s)),
                "rollout_share": round(rollout_s / (rollout_s + learn_s), 3),
                "mean_level": round(float(vec_env.terrain()[1].float().mean()), 3),
                "mean_return": round(statistics.fmean(returns), 3) if returns else "",
            })  # fmt: skip
            f.flush()
    if not first:  # once per call, not per chunk: a call cut off brings back nothing either way
        rsl_runs.export_onnx(runner, cfg, run_dir / "policy.onnx")
    summary = {"iteration": 0 if first else runner.current_learning_iteration + 1, "train_s": round(train_s, 1),
               "call_s": round(time.perf_counter() - t_call, 1), "device": torch.cuda.get_device_name()
               if device.startswith("cuda") else "cpu"}  # fmt: skip
    print(json.dumps(summary), flush=True)


if __name__ == "__main__":
    main()
