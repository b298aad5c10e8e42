"""The suite's metrics, statistics and reports: definitions checked on hand-made tallies and results."""

from __future__ import annotations

import csv
import json
import math
import pathlib

import numpy as np
import pytest

from evaluation import report, stats
from evaluation.episodes import Episode
from evaluation.tally import EpisodeResult, Tally
from tests.helpers import smoke_config


def cfg():
    return smoke_config()


def test_episode_metrics_follow_their_definitions() -> None:
    c = cfg()
    ep = Episode(terrain=0, level=0, seed=0, command="forward")  # 0.6 m/s

    def result(progress: float = 0.97, fell: bool = False) -> EpisodeResult:
        tally = Tally(c, [ep], mass=10.0)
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
    eps = [Episode(terrain=0, level=0, seed=s, command="forward") for s in range(2)]
    tally = Tally(c, eps, mass=10.0)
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


def test_wilson_interval_of_a_known_binomial() -> None:
    # 8 of 10: p = 0.8, centre (0.8 + 1.96^2/20) / (1 + 1.96^2/10) = 0.7168, half-width 0.2266
    lo, hi = stats.wilson_interval(8, 10)
    assert (lo, hi) == (pytest.approx(0.4902, abs=1e-4), pytest.approx(0.9433, abs=1e-4))
    assert stats.wilson_interval(0, 5)[0] == 0.0 and stats.wilson_interval(5, 5)[1] == pytest.approx(1.0)
    m, lo, hi = stats.mean_interval([1.0, 2.0, 3.0])
    assert m == 2.0 and hi - m == pytest.approx(1.96 / math.sqrt(3))


def test_aggregate_and_reports_are_written_and_parse(tmp_path: pathlib.Path) -> None:
    def res(terrain: str, level: int, ok: bool) -> EpisodeResult:
        return EpisodeResult(terrain, level, 0, "forward", not ok, 1.0 if ok else 0.1, 1.2, ok, 2.0, 0.1, 0.1, 2.0, 0.5)

    results = {
        "a": [res("flat", 0, True), res("flat", 0, False), res("stairs_up", 3, True)],
        "b": [res("flat", 0, True), res("flat", 0, True), res("stairs_up", 3, False)],
    }
    rows = [row for name, rs in results.items() for row in stats.aggregate(name, rs)]
    assert [(r["policy"], r["terrain"], r["success_rate"]) for r in rows] == [
        ("a", "flat", 0.5),
        ("a", "stairs_up", 1.0),
        ("b", "flat", 1.0),
        ("b", "stairs_up", 0.0),
    ]
    paths = report.write_report(rows, results, str(tmp_path))
    data = json.loads(pathlib.Path(paths["json"]).read_text())
    assert len(data["rows"]) == 4 and len(data["episodes"]["a"]) == 3
    with open(paths["csv"]) as f:
        assert len(list(csv.DictReader(f))) == 4
    assert pathlib.Path(paths["png"]).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
