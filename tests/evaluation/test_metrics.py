"""The suite's metrics, statistics and reports: definitions checked on hand-made tallies and results."""

from __future__ import annotations

import csv
import json
import math
import pathlib

import numpy as np
import pytest

from evaluation import report, stats
from evaluation.episodes import CHANGE_AT, Episode
from evaluation.tally import EpisodeResult, Tally
from tests.helpers import smoke_config


def cfg():
    return smoke_config()


def upright(n: int, yaw: float = 0.0) -> np.ndarray:
    """qpos [n, 19] of a level base facing `yaw`."""
    qpos = np.zeros((n, 19))
    qpos[:, 3], qpos[:, 6] = np.cos(yaw / 2), np.sin(yaw / 2)
    return qpos


def walk(command: str, steps: int, body_vel=(0.0, 0.0), yaw_rate: float = 0.0, yaw: float = 0.0, fell_at=None):
    """The tally of one episode of `command` whose base moves at `body_vel` [m/s] (facing `yaw`) and turns at
    `yaw_rate` [rad/s] for `steps` control steps."""
    c = cfg()
    tally = Tally(c, [Episode(terrain=0, level=0, seed=0, command=command)], mass=10.0)
    qvel = np.zeros((1, 18))
    qvel[0, :2] = [
        body_vel[0] * np.cos(yaw) - body_vel[1] * np.sin(yaw),
        body_vel[0] * np.sin(yaw) + body_vel[1] * np.cos(yaw),
    ]
    qvel[0, 5] = yaw_rate
    for t in range(steps):
        fell = np.array([fell_at == t])
        tally.add(upright(1, yaw), qvel, np.full((1, 12), 2.0), np.zeros(1), fell, np.zeros(1, bool))
    return tally.results()[0]


def test_distance_success_follows_its_definition() -> None:
    # 100 steps = 2 s at 0.6 m/s: commanded 1.2 m; success needs 0.8 * 1.2 = 0.96 m
    r = walk("forward", 100, body_vel=(0.49, 0.0))
    assert r.commanded == pytest.approx(1.2) and r.progress == pytest.approx(0.98) and r.success
    assert r.heading_error == 0.0 and r.lin_vel_error == pytest.approx(0.11)
    assert r.mean_abs_torque == pytest.approx(2.0) and r.duration_s == pytest.approx(2.0)
    assert not walk("forward", 100, body_vel=(0.47, 0.0)).success  # 0.94 m
    assert not walk("forward", 100, body_vel=(0.6, 0.0), fell_at=50).success
    assert not walk("lateral", 100, body_vel=(0.6, 0.0)).success  # the wrong direction is no progress


def test_turning_succeeds_only_if_the_yaw_rate_is_tracked() -> None:
    """turning = 0.5 m/s forward at 0.5 rad/s: 2 s ask for 1 rad; within 20% of it passes, straight does not."""
    assert walk("turning", 100, body_vel=(0.5, 0.0), yaw_rate=0.45).success  # 0.9 rad
    straight = walk("turning", 100, body_vel=(0.5, 0.0), yaw_rate=0.0)
    assert straight.progress == pytest.approx(1.0) and straight.yaw_commanded == pytest.approx(1.0)
    assert not straight.success  # full distance, no turn
    assert not walk("turning", 100, body_vel=(0.5, 0.0), yaw_rate=0.65).success  # 1.3 rad: too much


def test_held_headings_and_standing_still_are_part_of_success() -> None:
    assert not walk("forward", 100, body_vel=(0.6, 0.0), yaw=0.4).success  # 0.4 rad off the held heading
    assert walk("forward", 100, body_vel=(0.6, 0.0), yaw=0.2).success
    stand = walk("stand", 100)
    assert stand.commanded == 0.0 and stand.drift == 0.0 and stand.success
    drifting = walk("stand", 100, body_vel=(0.3, 0.0))  # 0.6 m in 2 s
    assert drifting.drift == pytest.approx(0.6) and not drifting.success


def test_a_command_change_scores_each_segment_with_its_own_command() -> None:
    """`change`: forward, then sideways from step k on; walking forward throughout covers the first segment."""
    c = cfg()
    k = round(CHANGE_AT * 100)
    forward_only = walk("change", 100, body_vel=(0.6, 0.0))
    assert forward_only.commanded == pytest.approx((0.6 * k + 0.4 * (100 - k)) * c.ctrl_dt)
    assert forward_only.progress == pytest.approx(0.6 * k * c.ctrl_dt) and not forward_only.success
    tally = Tally(c, [Episode(terrain=0, level=0, seed=0, command="change")], mass=10.0)
    for t in range(100):
        qvel = np.zeros((1, 18))
        qvel[0, :2] = (0.6, 0.0) if t < k else (0.0, 0.4)
        tally.add(upright(1), qvel, np.ones((1, 12)), np.zeros(1), np.zeros(1, bool), np.zeros(1, bool))
    result = tally.results()[0]
    assert result.progress == pytest.approx(forward_only.commanded) and result.success


def test_tally_sums_only_while_alive() -> None:
    c = cfg()
    eps = [Episode(terrain=0, level=0, seed=s, command="forward") for s in range(2)]
    tally = Tally(c, eps, mass=10.0)
    qvel = np.zeros((2, 18))
    qvel[:, 0] = 0.5  # 0.5 m/s forward
    for t in range(3):
        fell = np.array([t == 0, False])  # episode 0 falls on the first step (which still counts)
        tally.add(upright(2), qvel, np.ones((2, 12)), np.zeros(2), fell, np.zeros(2, bool))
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
        progress = 1.0 if ok else 0.1
        return EpisodeResult(
            terrain, level, 0, "forward", "dev", not ok, progress, 1.2, 0.1, 0.0, 0.0, 0.0, ok, 2.0, 0.1, 0.1, 2.0, 0.5
        )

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


def test_misses_name_each_untracked_part_and_overall_counts_them_among_episodes_that_stayed_up(
    capsys: pytest.CaptureFixture,
) -> None:
    from evaluation.tally import misses

    assert misses(3.4, 4.35, 0.0, 0.0, 0.02, 0.0) == ("distance",)  # a sidestep at 78% of its speed
    assert misses(3.5, 4.35, 0.0, 0.0, 0.02, 0.0) == ()
    assert misses(0.0, 0.0, 4.0, 5.5, math.nan, 0.7) == ("turn", "drift")  # NaN heading: none held
    assert misses(1.0, 1.0, 0.0, 0.0, 0.31, 0.0) == ("heading",)

    def res(fell: bool, progress: float, turned: float) -> EpisodeResult:
        ok = not fell and not misses(progress, 1.0, turned, 1.0, math.nan, 0.0)
        return EpisodeResult(
            "flat", 0, 0, "turning", "dev", fell, progress, 1.0, math.nan, turned, 1.0, 0.0, ok, 2.0, 0, 0, 1, 1
        )

    results = [res(False, 1.0, 1.0), res(False, 0.5, 0.5), res(False, 0.5, 1.0), res(True, 0.0, 0.0)]
    total = stats.overall("p", results)
    assert total["misses"] == {"distance": 2, "turn": 1, "heading": 0, "drift": 0} and total["falls"] == 1
    report.print_summary([total])
    assert "(up but missed: distance 2, turn 1)" in capsys.readouterr().out


def test_suite_table_names_what_up_episodes_missed(capsys: pytest.CaptureFixture) -> None:
    """benchmarks/suite_table.py --misses: a standing drift is its own miss, not a short distance (its commanded
    distance is zero)."""
    import sys

    sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[2] / "benchmarks"))
    import suite_table

    def ep(command: str, progress: float, commanded: float, drift: float, fell: bool = False) -> dict:
        keys = ("terrain", "command", "fell", "progress", "commanded", "yaw_turned", "yaw_commanded")
        values = ("flat", command, fell, progress, commanded, 0.0, 0.0)
        return {**dict(zip(keys, values)), "heading_error": math.nan, "drift": drift, "success": False}

    episodes = [ep("stand", 0.0, 0.0, 0.7), ep("lateral", 3.4, 4.4, 0.0), ep("lateral", 0.0, 4.0, 0.0, fell=True)]
    suite_table.print_misses("p", episodes)
    out = capsys.readouterr().out
    assert "| flat | stand | 1 | 0 | 0 | drift 1 |" in out and "| flat | lateral | 2 | 1 | 1 (0.77) | - |" in out


def test_scan_reach_keeps_the_near_scan_and_levels_the_rest() -> None:
    """benchmarks/scan_reach.py: the scan points within the reach read as they are, the others the near points'
    mean; reach 0 reads flat ground; the rest of the privileged observation is untouched."""
    import sys

    sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[2] / "benchmarks"))
    import scan_reach

    from envs.observations import scan_points, slice_of

    c = cfg()
    scan = slice_of(c, "privileged", "height_scan")
    privileged = np.random.default_rng(0).normal(size=(3, scan.stop + 5)).astype(np.float32)
    near, far = scan_reach.scan_columns(c, 0.3)
    ahead = np.abs(scan_points(c)[:, 0])
    assert len(near) == (ahead <= 0.3).sum() > 0 and len(near) + len(far) == scan.stop - scan.start
    cut = scan_reach.cut_scan(privileged, near, far)
    outside = np.r_[0 : scan.start, scan.stop : privileged.shape[1]]
    np.testing.assert_array_equal(cut[:, near], privileged[:, near])
    np.testing.assert_array_equal(cut[:, outside], privileged[:, outside])
    np.testing.assert_allclose(cut[:, far], np.repeat(privileged[:, near].mean(1, keepdims=True), len(far), 1))
    blind = scan_reach.cut_scan(privileged, *scan_reach.scan_columns(c, 0.0))
    assert not blind[:, scan].any() and (blind[:, outside] == privileged[:, outside]).all()
