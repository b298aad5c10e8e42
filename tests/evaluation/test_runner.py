"""The suite's runner in C MuJoCo (and its MJX mirror) on scripted policies with known outcomes, and on a user map."""

from __future__ import annotations

import dataclasses
import json
import pathlib
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

import envs
from evaluation import episodes, stats
from evaluation.policy import zero_policy
from evaluation.run import EvalRun, episodes_for
from evaluation.runner import run_episodes, worker_pool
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
    stand = run_episodes(cfg(), zero_policy, eps, nominal=True)
    assert [r.fell for r in stand] == [False, False]
    assert all(abs(r.progress) < 0.1 and not r.success for r in stand)  # standing still is no progress
    assert all(r.duration_s == pytest.approx(cfg().episode_s) for r in stand)
    asked_to_stand = episodes.suite(levels=(0,), seeds=1, terrains=("flat",), commands=("stand",))
    (still,) = run_episodes(cfg(), zero_policy, asked_to_stand, nominal=True)
    assert still.success and still.drift < 0.05 and still.heading_error < 0.05  # ... but is what `stand` asks
    fall = run_episodes(cfg(), collapse, eps, nominal=True)
    assert [r.fell for r in fall] == [True, True]
    assert all(r.duration_s < cfg().episode_s and not r.success for r in fall)


def test_mjx_rollout_of_the_suite_agrees_with_c_mujoco_on_scripted_policies() -> None:
    from evaluation import sim2sim

    eps = episodes.suite(levels=(0,), seeds=1, terrains=("flat", "stairs_up"))
    mjx = sim2sim.MjxSuite(cfg(), eps, nominal=True)
    stand, fall = mjx.run(zero_policy()), mjx.run(collapse())
    assert [r.fell for r in stand] == [False, False] and [r.fell for r in fall] == [True, True]
    assert all(r.duration_s == pytest.approx(cfg().episode_s) and abs(r.progress) < 0.1 for r in stand)
    c_stand = run_episodes(cfg(), zero_policy, eps, nominal=True)
    for a, b in zip(stand, c_stand):  # the same episode standing still: the same torques within a few %
        assert a.mean_abs_torque == pytest.approx(b.mean_abs_torque, rel=0.05)
    gap = sim2sim.gap_rows(stats.aggregate("zero", c_stand), stats.aggregate("zero", stand))
    assert [(g["terrain"], g["success_gap"], g["falls_c"], g["falls_mjx"]) for g in gap] == [
        ("flat", 0.0, 0, 0),
        ("stairs_up", 0.0, 0, 0),
    ]


def test_a_command_change_is_observed_in_the_first_step_scored_against_it() -> None:
    """`change` (forward, then sideways from CHANGE_AT on): in C MuJoCo and in its MJX mirror the
    policy's observation holds the sideways command in the first step the tally scores against it, as training's
    env observes a resampled command at once, and the forward one in every step before."""
    from envs import observations
    from evaluation import sim2sim

    c = cfg()
    start = observations.slice_of(c, "proprio", "command").start
    eps = episodes.suite(levels=(0,), seeds=1, terrains=("flat", "stairs_up"), commands=("change",))
    k = round(eps[0].segments[1].start * c.episode_steps)  # the first step of the sideways segment

    def recording(seen: list) -> Callable[[], Any]:
        def policy(obs: dict, first: np.ndarray) -> np.ndarray:
            seen.append(np.array(obs["proprio"][: len(eps), start : start + 2]))  # vx, vy of every episode
            return np.zeros((obs["proprio"].shape[0], 12), np.float32)

        return lambda: policy

    c_seen: list = []
    mjx_seen: list = []
    run_episodes(c, recording(c_seen), eps, nominal=True)
    sim2sim.MjxSuite(c, eps, nominal=True).run(recording(mjx_seen)())
    for seen in (c_seen, mjx_seen):
        vx, vy = np.stack(seen)[..., 0], np.stack(seen)[..., 1]
        assert (vx[:k] > 0).all() and (vy[:k] == 0).all()  # forward until the step before the change ...
        assert (vx[k:] == 0).all() and (vy[k:] > 0).all()  # ... sideways from the first step scored so


def test_user_map_episodes_run(tmp_path: pathlib.Path) -> None:
    heights = np.zeros((31, 31), np.float32)
    heights[:, 20:] = 0.05  # a 5 cm step ahead
    np.save(tmp_path / "step.npy", heights)
    run = EvalRun(terrain_file=str(tmp_path / "step.npy"), terrain_cell=0.1, seeds=1, nominal=True)
    user_cfg, eps = episodes_for(run, dataclasses.replace(envs.smoke(), episode_s=0.5))
    assert user_cfg.terrain.cells == 31 and eps[0].name == "file:step.npy"
    results = run_episodes(user_cfg, zero_policy, eps, nominal=True)
    assert not results[0].fell


def same(result: object) -> str:
    """A result as text, every field exactly (NaN equals NaN here, unlike in a float comparison)."""
    return json.dumps(dataclasses.asdict(result))


def test_an_episode_is_the_same_alone_in_a_full_batch_and_on_any_worker_count(dummy_teacher: pathlib.Path) -> None:
    """A JAX policy (the dummy teacher) on 34 episodes: three groups on two worker processes, the same episodes in
    this process, all three chunks in one twin, and episode 33 (the last chunk's) and episode 5 each run alone give
    identical results."""
    from pipeline.policies import policy_factories

    env_cfg, factories = policy_factories((str(dummy_teacher),))
    (factory,) = factories.values()
    eps = episodes.suite(levels=(0, 9), seeds=2, terrains=envs.TERRAIN_NAMES, commands=("forward", "turning"))[:34]
    with worker_pool(2) as pool:
        two = run_episodes(env_cfg, factory, eps, pool=pool)
    one = run_episodes(env_cfg, factory, eps, chunks_per_group=1)
    assert [same(r) for r in two] == [same(r) for r in one]
    grouped = run_episodes(env_cfg, factory, eps, chunks_per_group=3)
    assert [same(r) for r in grouped] == [same(r) for r in one]
    for k in (5, 33):
        (alone,) = run_episodes(env_cfg, factory, [eps[k]])
        assert same(alone) == same(two[k]), k
    assert len({r.progress for r in two}) == len(two)  # the episodes differ from one another (a mix-up would show)


def test_latency_delays_actions_and_observations() -> None:
    """With a whole control step of latency the servos keep their old targets through the step and the robot
    reports the state the step began from; with half of it, the new targets act for the second half."""
    from envs.twin import MujocoTwin

    c = episodes.nominal_config(cfg())
    heights = np.zeros((1, c.terrain.cells, c.terrain.cells), np.float32)
    runs = {}
    for ms in (0, 10, 20):
        twin = MujocoTwin(c, 1, latency_s=ms / 1e3)
        first = twin.reset(
            heights,
            [episodes.episode_dr(c, episodes.Episode(0, 0, 0, "forward"), True)],
            twin.home_qpos[None],
            np.zeros((1, 3)),
        )
        obs, _ = twin.step(np.full((1, 12), 1.0))
        runs[ms] = (first, obs, twin.datas[0].ctrl.copy(), twin.qpos.copy())
    default_pose = twin.default_pose
    np.testing.assert_array_equal(runs[20][2], default_pose)  # old targets all step long
    assert not np.allclose(runs[10][2], default_pose) and np.allclose(runs[10][2], runs[0][2])  # new ones from 10 ms
    np.testing.assert_array_equal(runs[20][1]["proprio"][:, :30], runs[20][0]["proprio"][:, :30])  # the start state
    assert not np.allclose(runs[0][1]["proprio"][:, 6:18], runs[0][0]["proprio"][:, 6:18])  # (it did move)
    with pytest.raises(ValueError, match="whole number"):
        MujocoTwin(c, 1, latency_s=0.007)


def test_the_pool_planned_from_the_flags_is_the_one_the_episodes_need(monkeypatch, tmp_path: pathlib.Path) -> None:
    """train.py eval starts its workers before reading any checkpoint: planned_workers (flags alone) must give
    the count evaluate would choose from the loaded policies and the episodes (on a machine of many cores, so
    that the suite's size, not the core count, decides)."""
    from evaluation import runner
    from evaluation.run import planned_workers

    monkeypatch.setattr(runner.os, "cpu_count", lambda: 64)
    np.save(tmp_path / "map.npy", np.zeros((40, 40), np.float32))
    cfg = envs.rough()
    runs = [
        EvalRun(policy=("a", "b", "c")),
        EvalRun(policy=("a",), full=True, levels=(0, 9)),
        EvalRun(policy=("a", "b"), commands=("lateral",), terrains=("stairs_up",), seeds=3, latency_ms=(0, 10, 20)),
        EvalRun(policy=("a",), terrain_file=str(tmp_path / "map.npy"), seeds=4),
        EvalRun(policy=("a", "b"), workers=1),
        EvalRun(policy=("a", "a")),  # (one path named twice is one policy)
    ]
    for run in runs:
        n_policies = len(set(run.policy)) * len(run.latency_ms)
        want = runner.worker_count(run.workers, n_policies, len(episodes_for(run, cfg)[1]))
        assert planned_workers(run) == want, run
    assert planned_workers(runs[0]) == 15 and planned_workers(runs[4]) == 1
