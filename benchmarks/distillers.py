"""Distillers side by side from one teacher at one env-step budget, same process and card: rsl_rl's Distillation
(MLP and LSTM students, Isaac Lab's defaults), brax's agents/bc (its MLP student, its defaults), this project's
DAgger and BC modes (the shipped recipe) and the ablations of our DAgger (ABLATIONS). Every rollout env is the
teacher's env with DAgger's uniform levels, the student sees proprioception only. Each student lands in
OUT_DIR/<system>/ as a checkpoint `train.py eval` scores; OUT_DIR/distillers.json gets env steps, wall-clock
(compiling included) and samples/s per system, and for rsl_rl's and ours the steady rollout rate: env steps per
second of an iteration's rollout with the teacher's relabelling (the median after the first iteration).

Usage (GPU): python3 benchmarks/distillers.py --teacher checkpoints/teacher --out-dir runs/distillers
    then: python train.py eval --policy runs/distillers/* --full --split test
CPU check:   python benchmarks/distillers.py --teacher checkpoints/teacher --num-envs 16 --budget 6000 --tiny
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import filecmp
import functools
import json
import math
import pathlib
import statistics
import sys
import time
from collections.abc import Callable

sys.path[:0] = [str(pathlib.Path(__file__).parents[1])]  # the repo root (no install needed)

# The ablations that explain our DAgger's difference from the peers, each one change to the shipped recipe:
# no aggregation (the buffer holds only the newest iteration, as rsl_rl's Distillation and brax's bc), the last
# iterate instead of the best (an ours_dagger run fills that row too: its final iterate), no history (one frame,
# no temporal convolutions), no latent loss.
ABLATIONS = ("ours_no_aggregation", "ours_last_iterate", "ours_no_history", "ours_no_latent")
SYSTEMS = ("rsl_mlp", "rsl_rnn", "brax_bc", "ours_dagger", "ours_gru", "ours_bc", *ABLATIONS)  # ours_gru: a GRU encoder


def rollout_env(teacher):
    from student.config import DaggerConfig, rollout_env_config

    return rollout_env_config(teacher.run.env, DaggerConfig())


class Deadline(Exception):
    """Ends an rsl_rl runner's `learn` from its iteration callback: rsl_rl's loop has no time limit."""


@dataclasses.dataclass
class RslProgress:
    """An rsl_rl iteration callback. Every `every` iterations it saves the student (`save(directory)`) as
    OUT/<name>_at<iterations>, a checkpoint the CPU suite scores, and records its env steps and wall-clock: success
    against wall-clock, for the time a peer takes to reach a share of the teacher's. It raises Deadline when one
    more iteration like the last would end past `max_seconds` from `t0`, so a run stops with its student instead of
    being killed without one. Time spent saving snapshots is kept out of the clock."""

    save: Callable[[pathlib.Path], object]
    out: pathlib.Path
    name: str
    t0: float
    steps_per_iteration: int
    every: int = 0
    max_seconds: float = 0.0
    done: int = 0
    saving_s: float = 0.0
    last_s: float = 0.0
    snapshots: list[dict] = dataclasses.field(default_factory=list)
    clock: Callable[[], float] = time.perf_counter

    def elapsed(self) -> float:
        return self.clock() - self.t0 - self.saving_s

    def __call__(self, runner: object, it: int, loss: dict, stats: dict) -> None:
        self.done += 1
        now = self.elapsed()
        if self.every and self.done % self.every == 0:
            snapshot = f"{self.name}_at{self.done}"
            t = self.clock()
            self.save(self.out / snapshot)
            self.saving_s += self.clock() - t
            steps = self.done * self.steps_per_iteration
            self.snapshots.append({"name": snapshot, "iterations": self.done, "env_steps": steps, "wall_s": now})
        iteration_s = now - self.last_s if self.done > 1 else 0.0  # (the first also holds the start and compiling)
        self.last_s = now
        if self.max_seconds and now + iteration_s > self.max_seconds:
            raise Deadline


def run_rsl(kind: str, teacher_dir: str, teacher, args, out: pathlib.Path, name: str) -> dict:
    from rsl_rl.runners import DistillationRunner

    from peers import rsl_runs, rsl_teacher
    from peers.rsl_env import RslVecEnv

    steps_per_env = 15 if args.tiny else 120
    iterations = max(1, args.budget // (args.num_envs * steps_per_env))
    t0 = time.perf_counter()
    env = RslVecEnv(rollout_env(teacher), args.num_envs, seed=args.seed)
    cfg = rsl_runs.distillation(
        teacher, kind, steps_per_env, num_learning_epochs=args.rsl_epochs, obs_normalization=args.rsl_normalize
    )
    device = "cuda:0" if env.device.startswith("cuda") else "cpu"
    runner = DistillationRunner(env, cfg, log_dir=str(out / "log"), device=device)
    runner.load(str(rsl_teacher.convert(teacher_dir, out / "log" / "teacher.pt")))
    times = rsl_runs.iteration_times(runner)
    save = functools.partial(save_student, cfg["student"], runner, teacher.run)
    per_iteration = args.num_envs * steps_per_env  # env steps
    progress = RslProgress(save, out, name, t0, per_iteration, args.snapshot_every, args.max_seconds)
    runner.iteration_callbacks.append(progress)
    try:
        runner.learn(iterations, init_at_random_ep_len=True)
    except Deadline:
        print(f"{name}: stopped by --max-seconds {args.max_seconds:g} after {progress.done} of {iterations} iterations")
    wall = progress.elapsed()
    collect_s = [rollout for rollout, _ in times]
    save(out / name)
    row = {
        "env_steps": progress.done * per_iteration,
        "wall_s": wall,
        "iterations": progress.done,
        "collect_samples_per_s": steady_rate(per_iteration, collect_s),
        "epochs": args.rsl_epochs,
        "obs_normalization": args.rsl_normalize,
    }
    if progress.done < iterations:
        row["stopped_by_deadline"] = True
    return {**row, "snapshots": progress.snapshots} if progress.snapshots else row


def save_student(student_cfg: dict, runner, teacher_run, path: pathlib.Path) -> None:
    """The rsl_rl runner's student as it is now, as a checkpoint `train.py eval` scores."""
    from peers.students import save_rsl_student

    save_rsl_student(path, student_cfg, runner.alg.get_policy(), teacher_run)


def steady_rate(steps: int, seconds: list[float]) -> float:
    """Env steps per second of a rollout of `steps` steps, from each iteration's rollout time: the median over
    the iterations after the first (which compiles), or the first alone when there is no other."""
    timed = seconds[1:] or seconds
    return steps / statistics.median(timed) if timed else math.nan


def run_brax_bc(teacher, args, out: pathlib.Path, name: str) -> dict:
    import jax
    from brax.training.agents.bc import networks as bc_networks
    from brax.training.agents.bc import train as bc

    import envs
    from peers.brax_env import brax_shim, teacher_inference_fn, wrap_for_brax_training
    from peers.students import save_brax_student

    brax_shim()
    demo_length = 16 if args.tiny else 100
    steps = max(1, args.budget // (args.num_envs * demo_length))
    network = {"hidden_layer_sizes": [32] * 4, "obs_key": "proprio", "tanh_squash": False}  # bc's default MLP
    t0 = time.perf_counter()
    env = envs.Go1Env(rollout_env(teacher))
    factory = functools.partial(
        bc_networks.make_bc_networks,
        policy_obs_key="proprio",
        policy_hidden_layer_sizes=tuple(network["hidden_layer_sizes"]),
    )
    _, params, _ = bc.train(
        demo_length=demo_length,
        teacher_inference_fn=teacher_inference_fn(teacher),
        env=wrap_for_brax_training(env),
        num_envs=args.num_envs,
        epochs=2 if args.tiny else 50,
        batch_size=16 if args.tiny else 256,
        dagger_steps=steps,
        tanh_squash=False,
        scramble_time=env.cfg.episode_steps,
        network_factory=factory,
        seed=args.seed,
    )
    jax.block_until_ready(params)
    wall = time.perf_counter() - t0
    save_brax_student(out / name, network, params, teacher.run)
    return {"env_steps": steps * args.num_envs * demo_length, "wall_s": wall, "iterations": steps}


def ours_config(system: str, teacher_dir: str, args, run_dir: pathlib.Path):
    """The StudentRun of one of our rows: the shipped recipe (dagger or bc mode) or one of its ABLATIONS."""
    from student.config import DaggerConfig, StudentNetworkConfig, StudentRun

    rollout = 16 if args.tiny else 100
    iterations = max(2, args.budget // (args.num_envs * rollout))
    d = DaggerConfig(mode="bc" if system == "ours_bc" else "dagger", iterations=iterations, rollout_length=rollout)
    if args.tiny:
        d = dataclasses.replace(d, eval_envs=4, eval_steps=16, minibatch_size=64, buffer_frames=20_000)
    net = StudentNetworkConfig()
    if system == "ours_no_aggregation":  # room for one iteration's training frames, the newest kept
        d = dataclasses.replace(d, buffer_frames=args.num_envs * rollout, reservoir=False)
    elif system == "ours_no_history":
        net = dataclasses.replace(net, history_len=1, dilations=())
    elif system == "ours_gru":
        net = dataclasses.replace(net, encoder="gru")
    elif system == "ours_no_latent":
        d = dataclasses.replace(d, latent_coef=0.0)
    return StudentRun(teacher=teacher_dir, num_envs=args.num_envs, dagger=d, network=net, run_dir=str(run_dir),
                      seed=args.seed)  # fmt: skip


STAGES = ("time/collect_s", "time/fit_s", "time/eval_s")  # an iteration's timed stages in our metrics.csv


def run_ours(system: str, teacher_dir: str, args, out: pathlib.Path, name: str) -> dict:
    import shutil

    from student import checkpoint
    from student import train as student_train

    run_dir = out / "log" / name
    cfg = ours_config(system, teacher_dir, args, run_dir)
    t0 = time.perf_counter()
    summary = student_train.run(cfg)
    wall = time.perf_counter() - t0
    pick = "final" if system == "ours_last_iterate" or not (run_dir / "best").is_dir() else "best"
    shutil.copytree(run_dir / pick, out / name, dirs_exist_ok=True)
    if system == "ours_dagger" and (run_dir / "final").is_dir():
        # the last-iterate ablation is this very run under the other selection rule: same data, same seed
        shutil.copytree(run_dir / "final", out / last_iterate_name(name), dirs_exist_ok=True)
    with open(run_dir / "metrics.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    collect_s = [float(r["time/collect_s"]) for r in rows if r.get("wall_clock_s")]
    row = {
        "env_steps": float(summary["env_steps"]),
        "wall_s": wall,
        "iterations": cfg.dagger.iterations,
        "collect_samples_per_s": steady_rate(cfg.num_envs * cfg.dagger.rollout_length, collect_s),
        "run_clock_s": float(summary["wall_clock_s"]),
        **where_the_time_went(rows),
    }
    (out / "metrics").mkdir(exist_ok=True)
    shutil.copyfile(run_dir / "metrics.csv", out / "metrics" / f"{name}.csv")  # (the per-iteration times)
    # the run's clock starts inside student_train.run: snapshots get the few seconds before it, as `wall` has them
    snapshots = ours_snapshots(rows, args.snapshot_every, name, wall - row["run_clock_s"])
    for snap in snapshots:
        shutil.copytree(checkpoint.iterate_dir(run_dir, snap["iterate"]), out / snap["name"], dirs_exist_ok=True)
    return {**row, "snapshots": snapshots} if snapshots else row


def where_the_time_went(rows: list[dict]) -> dict[str, float]:
    """From our run's metrics.csv rows: its compiling (row 0, written before the first iteration, holds it), the
    first iteration's wall-clock from the run's start (with most of the compiling) and the collect+fit+eval seconds
    of the later iterations. The run's clock less the last two is what the iterations spent between their stages
    (saving iterates)."""
    timed = [r for r in rows if r.get("wall_clock_s")]
    return {
        "compile_s": float(rows[0].get("time/compile_s") or math.nan) if rows else math.nan,
        "first_iteration_s": float(timed[0]["wall_clock_s"]) if timed else math.nan,
        "later_iterations_s": sum(float(r[k]) for r in timed[1:] for k in STAGES),
    }


def ours_snapshots(rows: list[dict], every: int, name: str, offset_s: float) -> list[dict]:
    """From our run's metrics.csv rows: every `every` DAgger iterations, the iterate it fitted (its raw student,
    as rsl_rl's snapshots are theirs, not the best-iterate pick) with its env steps and wall-clock."""
    if not every:
        return []
    timed = [(int(float(r["iteration"])), r) for r in rows if r.get("wall_clock_s")]
    return [
        {
            "name": f"{name}_at{i}",
            "iterations": i,
            "iterate": int(float(r["iterate"])),
            "env_steps": float(r["env_steps"]),
            "wall_s": float(r["wall_clock_s"]) + offset_s,
        }
        for i, r in timed
        if i % every == 0
    ]


def last_iterate_name(dagger_name: str) -> str:
    """The row an ours_dagger run also fills: ours_dagger<tag> -> ours_last_iterate<tag>."""
    return "ours_last_iterate" + dagger_name.removeprefix("ours_dagger")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--teacher", required=True)
    parser.add_argument("--out-dir", default="runs/distillers")
    parser.add_argument("--systems", nargs="+", choices=SYSTEMS, default=list(SYSTEMS))
    parser.add_argument("--budget", type=int, default=6_144_000, help="env steps per system (ours: 6.1M)")
    parser.add_argument("--num-envs", type=int, default=4096)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--tiny", action="store_true", help="short rollouts and fits: a CPU check of the script")
    parser.add_argument(
        "--rsl-epochs", type=int, default=2, help="rsl_rl Distillation's epochs per update (Isaac Lab: 2)"
    )
    parser.add_argument(
        "--rsl-normalize", action="store_true", help="rsl_rl's empirical normalizer on the student's input"
    )
    parser.add_argument("--tag", default="", help="suffix of the systems' names in OUT_DIR (a tuning variant)")
    parser.add_argument(
        "--snapshot-every",
        type=int,
        default=0,
        help="save the student every N iterations as OUT_DIR/<name>_at<N*k>, with its wall-clock (rsl_rl's and ours)",
    )
    parser.add_argument(
        "--max-seconds",
        type=float,
        default=0.0,
        help="rsl_rl rows: stop before an iteration would end past this many seconds from the system's start, "
        "keeping the student (0: no limit)",
    )
    parser.add_argument(
        "--concurrent",
        type=int,
        default=1,
        help="runs sharing the card with this one (recorded: above 1 its wall-clock and rates are not its own)",
    )
    args = parser.parse_args()

    import jax

    from teacher.checkpoint import load_teacher

    teacher = load_teacher(args.teacher)
    out = pathlib.Path(args.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    results_path = out / "distillers.json"
    results = json.loads(results_path.read_text()) if results_path.is_file() else {}
    for system in args.systems:
        name = f"{system}{args.tag}"  # its student's directory in OUT_DIR and its key in distillers.json
        print(f"=== {name}", flush=True)
        if system.startswith("rsl_"):
            row = run_rsl(system.removeprefix("rsl_"), args.teacher, teacher, args, out, name)
        elif system == "brax_bc":
            row = run_brax_bc(teacher, args, out, name)
        else:
            row = run_ours(system, args.teacher, args, out, name)
        row["samples_per_s"] = row["env_steps"] / row["wall_s"] if row["wall_s"] > 0 else math.nan
        device = jax.devices()[0].device_kind  # the card: wall-clock and rates compare only within one
        results[name] = {**row, "num_envs": args.num_envs, "budget": args.budget, "seed": args.seed, "device": device}
        if args.concurrent > 1:
            results[name]["concurrent"] = args.concurrent
        if system == "ours_dagger" and (out / last_iterate_name(name)).is_dir():
            last = out / last_iterate_name(name)
            same = filecmp.cmp(last / "params.msgpack", out / name / "params.msgpack", shallow=False)
            # when the best iterate is the last one the row is the same student: its scores are the dagger row's
            rest = {k: v for k, v in results[name].items() if k != "snapshots"}  # (the dagger row's curve)
            results[last.name] = {**rest, "from": name, **({"identical_to": name} if same else {})}
        results_path.write_text(json.dumps(results, indent=1))  # after every system: a cut-off call keeps the rest
        print(json.dumps({name: results[name]}), flush=True)


if __name__ == "__main__":
    main()
