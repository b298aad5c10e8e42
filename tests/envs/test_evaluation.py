"""The CPU evaluation suite: scripted policies with known outcomes, metric definitions, intervals, user maps,
reports."""

from __future__ import annotations

import csv
import dataclasses
import json
import math
import pathlib

import numpy as np
import pytest

import envs
from envs import evaluation as ev
from envs import terrain_file
from tests.conftest import smoke_config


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


@pytest.mark.slow
def test_scripted_policies_give_the_expected_falls() -> None:
    eps = ev.suite(levels=(0,), seeds=1, terrains=("flat", "stairs_up"))
    stand = ev.run_episodes(cfg(), ev.zero_policy, eps, nominal=True, workers=1)
    assert [r.fell for r in stand] == [False, False]
    assert all(abs(r.progress) < 0.1 and not r.success for r in stand)  # standing still is no progress
    assert all(r.duration_s == pytest.approx(cfg().episode_s) for r in stand)
    fall = ev.run_episodes(cfg(), collapse, eps, nominal=True, workers=1)
    assert [r.fell for r in fall] == [True, True]
    assert all(r.duration_s < cfg().episode_s and not r.success for r in fall)


def test_episode_metrics_follow_their_definitions() -> None:
    c = cfg()
    ep = ev.Episode(terrain=0, level=0, seed=0, command="forward")  # 0.6 m/s

    def result(progress: float = 0.97, fell: bool = False) -> ev.EpisodeResult:
        tally = ev.Tally(c, [ep], mass=10.0)
        tally.acc = {
            "progress": np.array([progress]),
            "lin_err2": np.array([100 * 0.01]),
            "yaw_err2": np.array([100 * 0.04]),
            "torque": np.array([100 * 2.0]),
            "work": np.array([12.0]),
            "steps": np.array([100.0]),
        }
        tally.fell[:] = fell
        return tally.results()[0]

    # 100 steps = 2 s: commanded 1.2 m; success needs 0.8 * 1.2 = 0.96 m
    r = result()
    assert r.commanded == pytest.approx(1.2) and r.success
    assert r.lin_vel_error == pytest.approx(0.1) and r.yaw_rate_error == pytest.approx(0.2)
    assert r.mean_abs_torque == pytest.approx(2.0)
    assert r.cost_of_transport == pytest.approx(12.0 / (10.0 * 9.81 * 0.97))
    assert not result(progress=0.95).success
    assert not result(fell=True).success


def test_tally_sums_only_while_alive() -> None:
    c = cfg()
    eps = [ev.Episode(terrain=0, level=0, seed=s, command="forward") for s in range(2)]
    tally = ev.Tally(c, eps, mass=10.0)
    qpos = np.zeros((2, 19))
    qpos[:, 3] = 1.0  # upright, facing +x
    qvel = np.zeros((2, 18))
    qvel[:, 0] = 0.5  # 0.5 m/s forward
    torques = np.ones((2, 12))
    for t in range(3):
        fell = np.array([t == 0, False])  # episode 0 falls on the first step (which still counts)
        tally.add(qpos, qvel, torques, np.zeros(2), fell, np.zeros(2, bool))
    assert list(tally.acc["steps"]) == [1.0, 3.0]
    np.testing.assert_allclose(tally.acc["progress"], [0.5 * c.ctrl_dt, 1.5 * c.ctrl_dt])
    assert [r.fell for r in tally.results()] == [True, False]


@pytest.mark.slow
def test_mjx_rollout_of_the_suite_agrees_with_c_mujoco_on_scripted_policies() -> None:
    from envs import sim2sim

    eps = ev.suite(levels=(0,), seeds=1, terrains=("flat", "stairs_up"))
    mjx = sim2sim.MjxSuite(cfg(), eps, nominal=True)
    stand, fall = mjx.run(ev.zero_policy()), mjx.run(collapse())
    assert [r.fell for r in stand] == [False, False] and [r.fell for r in fall] == [True, True]
    assert all(r.duration_s == pytest.approx(cfg().episode_s) and abs(r.progress) < 0.1 for r in stand)
    c_stand = ev.run_episodes(cfg(), ev.zero_policy, eps, nominal=True, workers=1)
    for a, b in zip(stand, c_stand):  # the same episode standing still: the same torques within a few %
        assert a.mean_abs_torque == pytest.approx(b.mean_abs_torque, rel=0.05)
    gap = sim2sim.gap_rows(ev.aggregate("zero", c_stand), ev.aggregate("zero", stand))
    assert [(g["terrain"], g["success_gap"], g["falls_c"], g["falls_mjx"]) for g in gap] == [
        ("flat", 0.0, 0, 0),
        ("stairs_up", 0.0, 0, 0),
    ]


def test_wilson_interval_of_a_known_binomial() -> None:
    # 8 of 10: p = 0.8, centre (0.8 + 1.96^2/20) / (1 + 1.96^2/10) = 0.7168, half-width 0.2266
    lo, hi = ev.wilson_interval(8, 10)
    assert (lo, hi) == (pytest.approx(0.4902, abs=1e-4), pytest.approx(0.9433, abs=1e-4))
    assert ev.wilson_interval(0, 5)[0] == 0.0 and ev.wilson_interval(5, 5)[1] == pytest.approx(1.0)
    m, lo, hi = ev.mean_interval([1.0, 2.0, 3.0])
    assert m == 2.0 and hi - m == pytest.approx(1.96 / math.sqrt(3))


def test_aggregate_and_reports_are_written_and_parse(tmp_path: pathlib.Path) -> None:
    def res(terrain: str, level: int, ok: bool) -> ev.EpisodeResult:
        return ev.EpisodeResult(
            terrain, level, 0, "forward", not ok, 1.0 if ok else 0.1, 1.2, ok, 2.0, 0.1, 0.1, 2.0, 0.5
        )

    results = {
        "a": [res("flat", 0, True), res("flat", 0, False), res("stairs_up", 3, True)],
        "b": [res("flat", 0, True), res("flat", 0, True), res("stairs_up", 3, False)],
    }
    rows = [row for name, rs in results.items() for row in ev.aggregate(name, rs)]
    assert [(r["policy"], r["terrain"], r["success_rate"]) for r in rows] == [
        ("a", "flat", 0.5),
        ("a", "stairs_up", 1.0),
        ("b", "flat", 1.0),
        ("b", "stairs_up", 0.0),
    ]
    paths = ev.write_report(rows, results, str(tmp_path))
    data = json.loads(pathlib.Path(paths["json"]).read_text())
    assert len(data["rows"]) == 4 and len(data["episodes"]["a"]) == 3
    with open(paths["csv"]) as f:
        assert len(list(csv.DictReader(f))) == 4
    assert pathlib.Path(paths["png"]).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def write(tmp_path: pathlib.Path, name: str, array: np.ndarray) -> str:
    path = tmp_path / name
    np.save(path, array)
    return str(path)


@pytest.mark.parametrize(
    "array, message",
    [
        (np.zeros((40, 40, 2)), "must be 2-D"),
        (np.where(np.eye(40) > 0, np.nan, 0.0), "NaN or infinite"),
        (np.full((40, 40), np.inf), "NaN or infinite"),
        (np.zeros((10, 10)), "need at least"),
        (np.array([["a"] * 30] * 30), "must be numbers"),
    ],
    ids=["rank", "nan", "inf", "small", "strings"],
)
def test_malformed_user_maps_are_one_line_errors(tmp_path: pathlib.Path, array: np.ndarray, message: str) -> None:
    with pytest.raises(terrain_file.TerrainFileError, match=message) as err:
        terrain_file.load(write(tmp_path, "map.npy", array), cell=0.1)
    assert "\n" not in str(err.value)


def test_unreadable_and_missing_user_maps(tmp_path: pathlib.Path) -> None:
    bad = tmp_path / "map.npy"
    bad.write_bytes(b"not a numpy file")
    with pytest.raises(terrain_file.TerrainFileError, match="cannot read"):
        terrain_file.load(bad, cell=0.1)
    with pytest.raises(terrain_file.TerrainFileError, match="no such file"):
        terrain_file.load(tmp_path / "nope.npy", cell=0.1)
    (tmp_path / "map.txt").write_text("1 2 3")
    with pytest.raises(terrain_file.TerrainFileError, match="unsupported extension"):
        terrain_file.load(tmp_path / "map.txt", cell=0.1)


def test_png_user_map_scales_grey_levels(tmp_path: pathlib.Path) -> None:
    from PIL import Image

    img = np.zeros((30, 40), np.uint8)
    img[:, 20:] = 255
    Image.fromarray(img).save(tmp_path / "map.png")
    h = terrain_file.load(tmp_path / "map.png", cell=0.1, png_height=0.2)
    assert h.shape == (30, 40) and h.max() == pytest.approx(0.2) and h.min() == 0.0
    sq = terrain_file.pad_square(h)
    assert sq.shape == (40, 40) and np.all(sq[0] == sq[5])  # padded with edge rows, no cliff


@pytest.mark.slow
def test_user_map_episodes_run(tmp_path: pathlib.Path) -> None:
    heights = np.zeros((31, 31), np.float32)
    heights[:, 20:] = 0.05  # a 5 cm step ahead
    run = ev.EvalRun(terrain_file=write(tmp_path, "step.npy", heights), terrain_cell=0.1, seeds=1, nominal=True)
    user_cfg, eps = ev.episodes_for(run, dataclasses.replace(envs.smoke(), episode_s=0.5))
    assert user_cfg.terrain.cells == 31 and eps[0].name == "file:step.npy"
    results = ev.run_episodes(user_cfg, ev.zero_policy, eps, nominal=True, workers=1)
    assert not results[0].fell
