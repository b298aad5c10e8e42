"""benchmarks/distillers.py's rows of our own: the shipped recipe and each ablation valid for the shipped teacher's
env, each differing from the recipe in exactly the one thing its name says."""

from __future__ import annotations

import argparse
import dataclasses
import pathlib
import sys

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
