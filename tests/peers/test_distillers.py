"""benchmarks/distillers.py's rows of our own: the shipped recipe and each ablation valid for the shipped teacher's
env, each differing from the recipe in exactly the one thing its name says."""

from __future__ import annotations

import argparse
import dataclasses
import math
import pathlib
import sys

import pytest

from student.config import validate
from teacher.checkpoint import load_teacher

ROOT = pathlib.Path(__file__).parents[2]
sys.path.insert(0, str(ROOT / "benchmarks"))
import distillers  # noqa: E402


def test_each_ablation_changes_one_thing_of_the_recipe() -> None:
    env = load_teacher(ROOT / "checkpoints" / "teacher").run.env
    args = argparse.Namespace(tiny=False, budget=6_144_000, num_envs=4096, seed=0)
    ours = [s for s in distillers.SYSTEMS if s.startswith("ours_")]
    runs = {s: distillers.ours_config(s, "checkpoints/teacher", args, pathlib.Path("runs/x")) for s in ours}
    for run in runs.values():
        validate(run, env)
    recipe = runs["ours_dagger"]
    assert recipe.dagger.iterations * 4096 * recipe.dagger.rollout_length == 6_144_000
    changed = {s: {k for k in ("dagger", "network") if getattr(r, k) != getattr(recipe, k)} for s, r in runs.items()}
    assert changed["ours_last_iterate"] == set()  # the same run, its final iterate kept instead of the best
    assert dataclasses.replace(runs["ours_no_latent"].dagger, latent_coef=1.0) == recipe.dagger
    assert runs["ours_no_history"].network.history_len == 1 and changed["ours_no_history"] == {"network"}
    no_agg = runs["ours_no_aggregation"].dagger
    assert no_agg.buffer_frames == 4096 * no_agg.rollout_length and not no_agg.reservoir
    assert runs["ours_bc"].dagger.mode == "bc"
    assert dataclasses.replace(runs["ours_gru"].network, encoder="tcn") == recipe.network
    assert distillers.last_iterate_name("ours_dagger_s1") == "ours_last_iterate_s1"  # the row its final fills


def test_table_pools_seeds_and_scores_identical_students_once() -> None:
    import distillers_table

    runs = {
        "ours_dagger": {"seed": 0, "env_steps": 6e6, "wall_s": 100.0, "device": "A"},
        "ours_dagger_s1": {"seed": 1, "env_steps": 6e6, "wall_s": 140.0, "device": "B"},
        "ours_last_iterate_s1": {"seed": 1, "env_steps": 6e6, "wall_s": 140.0, "device": "B"},
        "ours_last_iterate_s2": {"seed": 2, "env_steps": 6e6, "wall_s": 120.0, "identical_to": "ours_dagger_s2"},
    }
    total = {"episodes": 100, "progress_m": 3.0}
    full = {
        "teacher": {**total, "success_rate": 0.9},
        "ours_dagger": {**total, "success_rate": 0.8},
        "ours_dagger_s1": {**total, "success_rate": 0.9},
        "ours_dagger_s2": {**total, "success_rate": 0.7},
        "ours_last_iterate_s1": {**total, "success_rate": 0.6},
    }
    assert distillers_table.system_of("rsl_mlp_norm_e8_s12") == "rsl_mlp_norm_e8"
    s = distillers_table.score(["ours_dagger", "ours_dagger_s1"], runs, full)
    assert (s["seeds"], s["min"], s["max"]) == (2, 0.8, 0.9) and abs(s["mean"] - 0.85) < 1e-12
    assert s["pooled"][0] < 0.85 < s["pooled"][1]
    last = distillers_table.score(["ours_last_iterate_s1", "ours_last_iterate_s2"], runs, full)
    assert abs(last["mean"] - 0.65) < 1e-12  # seed 2's final iterate is seed 2's best: scored as that run
    assert distillers_table.speed([runs["ours_dagger"], runs["ours_dagger_s1"]], "B")["wall_s"] == 140.0
    shared = {"seed": 3, "env_steps": 6e6, "wall_s": 400.0, "device": "B", "concurrent": 4}
    assert distillers_table.speed([runs["ours_dagger_s1"], shared], "B")["wall_s"] == 140.0  # not its own time
    assert distillers_table.speed([shared], "B")["wall_s"] is None
    rows = distillers_table.table(runs, full, {}, "B")
    assert rows[2].startswith("| ours_dagger | 0,1 |") and "94.4%" in rows[2]  # best mean first, share of teacher
    assert all(row.count("|") == 7 for row in rows)  # no default-suite files: no default column
    assert distillers_table.table(runs, full, full, "B")[2].count("|") == 8


def test_table_names_the_flag_of_an_unreadable_file(tmp_path: pathlib.Path) -> None:
    import distillers_table

    (tmp_path / "runs.json").write_text('{"ours_dagger": {}}')
    with pytest.raises(SystemExit, match=r"--full .*missing.json: cannot read it as JSON"):
        distillers_table.merge_totals([str(tmp_path / "missing.json")])
    with pytest.raises(SystemExit, match=r"--default .*runs.json: no `totals`"):
        distillers_table.merge_totals([str(tmp_path / "runs.json")], "--default")


def test_rsl_progress_saves_snapshots_and_stops_before_the_deadline(tmp_path: pathlib.Path) -> None:
    """The rsl_rl iteration callback: a snapshot every `every` iterations with its env steps and a clock that
    leaves out the saving; Deadline once one more iteration like the last would end past max_seconds."""
    now, saved = [100.0], []

    def save(path: pathlib.Path) -> None:
        saved.append(path.name)
        now[0] += 5.0  # saving takes 5 s: not on the clock

    progress = distillers.RslProgress(save, tmp_path, "rsl_x", 100.0, 64, every=2, clock=lambda: now[0])
    for it in range(4):
        now[0] += 10.0  # an iteration: 10 s
        progress(None, it, {}, {})
    assert saved == ["rsl_x_at2", "rsl_x_at4"] and progress.done == 4
    assert [(s["env_steps"], s["wall_s"]) for s in progress.snapshots] == [(128, 20.0), (256, 40.0)]
    assert progress.elapsed() == 40.0
    clock = [0.0]
    late = distillers.RslProgress(save, tmp_path, "r", 0.0, 64, max_seconds=35.0, clock=lambda: clock[0])
    for it in range(2):
        clock[0] += 10.0
        late(None, it, {}, {})  # 10 s, then 20 s in: one more iteration would end by 30 s
    clock[0] += 10.0
    with pytest.raises(distillers.Deadline):
        late(None, 2, {}, {})  # 30 s in: one more would end at 40 s, past 35 s
    assert late.done == 3 and not late.snapshots
    clock[0] = 30.0
    slow_start = distillers.RslProgress(save, tmp_path, "r", 0.0, 64, max_seconds=35.0, clock=lambda: clock[0])
    slow_start(None, 0, {}, {})  # a first iteration of 30 s (start-up, compiling) is no forecast: it goes on


def test_the_curve_finds_the_first_snapshot_at_95_percent_of_the_teacher() -> None:
    import distillers_table

    snapshots = [{"name": f"r_at{k}", "iterations": k, "env_steps": k * 100, "wall_s": 10.0 * k} for k in (2, 4)]
    row = {"iterations": 5, "env_steps": 500, "wall_s": 52.0, "device": "A", "snapshots": snapshots}
    totals = {name: {"success_rate": rate} for name, rate in (("teacher", 0.9), ("r_at2", 0.5), ("r_at4", 0.86))}
    lines = distillers_table.curve("r", row, {**totals, "r": {"success_rate": 0.88}})
    assert lines[0] == "r (A):" and len(lines) == 5  # two snapshots, the run's own student, the verdict
    assert lines[1] == "  r_at2: 2 iterations, 0.00M env steps, 20.0 s: 0.500 (55.6% of the teacher)"
    assert lines[3].startswith("  r: 5 iterations")
    assert lines[-1] == "  95% of the teacher at 40.0 s"  # 0.86 >= 0.95 x 0.9
    short = distillers_table.curve("r", row, {**totals, "r_at4": {"success_rate": 0.8}})  # the run's own: unscored
    assert short[-1] == "  95% of the teacher not reached in 40.0 s, 0.00M env steps"
    both = distillers_table.curve("r", row, {**totals, "r_at4": {"success_rate": 0.8}}, shares=(0.95, 0.5))
    assert both[-2:] == [short[-1], "  50% of the teacher at 20.0 s"]  # one verdict per share, in their order
    assert distillers_table.curve("r", {**row, "snapshots": []}, totals) == []  # no snapshots: no curve


def test_our_snapshots_are_the_raw_iterates_on_the_runs_clock() -> None:
    rows = [{"iteration": "0", "iterate": "1", "wall_clock_s": "", "env_steps": ""}]
    rows += [{"iteration": f"{i}.0", "iterate": str(i + 1), "wall_clock_s": str(10.0 * i), "env_steps": str(100 * i)}
             for i in range(1, 6)]  # fmt: skip
    snaps = distillers.ours_snapshots(rows, 2, "ours_dagger_s1", offset_s=3.0)
    assert [(s["name"], s["iterate"], s["env_steps"], s["wall_s"]) for s in snaps] == [
        ("ours_dagger_s1_at2", 3, 200.0, 23.0),
        ("ours_dagger_s1_at4", 5, 400.0, 43.0),
    ]
    assert distillers.ours_snapshots(rows, 0, "x", 0.0) == []


def test_our_rows_split_the_run_clock_into_compiling_the_first_iteration_and_the_rest() -> None:
    stages = {"time/collect_s": "1.0", "time/fit_s": "2.0", "time/eval_s": "0.5"}
    rows = [{"iteration": "0", "wall_clock_s": "", "time/compile_s": "60.0"}]
    rows += [{"iteration": f"{i}.0", "wall_clock_s": str(70.0 + 4.0 * i), **stages} for i in range(1, 4)]
    split = distillers.where_the_time_went(rows)
    assert split == {"compile_s": 60.0, "first_iteration_s": 74.0, "later_iterations_s": 7.0}  # 2 later x 3.5 s
    assert math.isnan(distillers.where_the_time_went([])["compile_s"])  # no rows: nothing to split, no error
