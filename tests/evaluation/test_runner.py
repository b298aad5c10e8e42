"""The suite's runner in C MuJoCo (and its MJX mirror) on scripted policies with known outcomes, and on a user map."""

from __future__ import annotations

import dataclasses
import pathlib

import numpy as np
import pytest

import envs
from evaluation import episodes, stats
from evaluation.policy import zero_policy
from evaluation.run import EvalRun, episodes_for
from evaluation.runner import run_episodes
from tests.helpers import smoke_config

pytestmark = pytest.mark.slow


class Collapse:
    """Folds every knee fully: the trunk drops onto the ground, a fall."""

    def __call__(self, obs: dict, first: np.ndarray) -> np.ndarray:
        a = np.zeros((obs["proprio"].shape[0], 12), np.float32)
        a[:, 1::3] = 4.0  # thighs forward
        a[:, 2::3] = 4.0  # knees up (towards -0.888 rad: a straight, weak leg)
        return a


def collapse() -> Collapse:
    return Collapse()


def cfg() -> envs.EnvConfig:
    """The smoke env (2 s episodes): that of tests/conftest.py's dummy teacher, so the CLI eval test
    (tests/test_cli.py) runs the MJX programs compiled here."""
    return smoke_config()


def test_scripted_policies_give_the_expected_falls() -> None:
    eps = episodes.suite(levels=(0,), seeds=1, terrains=("flat", "stairs_up"))
    stand = run_episodes(cfg(), zero_policy, eps, nominal=True, workers=1)
    assert [r.fell for r in stand] == [False, False]
    assert all(abs(r.progress) < 0.1 and not r.success for r in stand)  # standing still is no progress
    assert all(r.duration_s == pytest.approx(cfg().episode_s) for r in stand)
    fall = run_episodes(cfg(), collapse, eps, nominal=True, workers=1)
    assert [r.fell for r in fall] == [True, True]
    assert all(r.duration_s < cfg().episode_s and not r.success for r in fall)


def test_mjx_rollout_of_the_suite_agrees_with_c_mujoco_on_scripted_policies() -> None:
    from evaluation import sim2sim

    eps = episodes.suite(levels=(0,), seeds=1, terrains=("flat", "stairs_up"))
    mjx = sim2sim.MjxSuite(cfg(), eps, nominal=True)
    stand, fall = mjx.run(zero_policy()), mjx.run(collapse())
    assert [r.fell for r in stand] == [False, False] and [r.fell for r in fall] == [True, True]
    assert all(r.duration_s == pytest.approx(cfg().episode_s) and abs(r.progress) < 0.1 for r in stand)
    c_stand = run_episodes(cfg(), zero_policy, eps, nominal=True, workers=1)
    for a, b in zip(stand, c_stand):  # the same episode standing still: the same torques within a few %
        assert a.mean_abs_torque == pytest.approx(b.mean_abs_torque, rel=0.05)
    gap = sim2sim.gap_rows(stats.aggregate("zero", c_stand), stats.aggregate("zero", stand))
    assert [(g["terrain"], g["success_gap"], g["falls_c"], g["falls_mjx"]) for g in gap] == [
        ("flat", 0.0, 0, 0),
        ("stairs_up", 0.0, 0, 0),
    ]


def test_user_map_episodes_run(tmp_path: pathlib.Path) -> None:
    heights = np.zeros((31, 31), np.float32)
    heights[:, 20:] = 0.05  # a 5 cm step ahead
    np.save(tmp_path / "step.npy", heights)
    run = EvalRun(terrain_file=str(tmp_path / "step.npy"), terrain_cell=0.1, seeds=1, nominal=True)
    user_cfg, eps = episodes_for(run, dataclasses.replace(envs.smoke(), episode_s=0.5))
    assert user_cfg.terrain.cells == 31 and eps[0].name == "file:step.npy"
    results = run_episodes(user_cfg, zero_policy, eps, nominal=True, workers=1)
    assert not results[0].fell
