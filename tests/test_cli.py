"""train.py end to end, as a user runs it."""

from __future__ import annotations

import os
import pathlib
import subprocess
import sys

import pytest

ROOT = pathlib.Path(__file__).parents[1]


def run(*args: str, timeout: int = 600) -> subprocess.CompletedProcess:
    env = {**os.environ, "JAX_PLATFORMS": "cpu"}
    return subprocess.run(
        [sys.executable, str(ROOT / "train.py"), *args], capture_output=True, text=True, timeout=timeout, env=env
    )


@pytest.mark.slow
def test_demo_runs_end_to_end() -> None:
    out = run("demo", "--mjx-envs", "2", "--mjx-steps", "3", "--stand-s", "0.2")
    assert out.returncode == 0, out.stderr[-2000:]
    for name in ("flat", "stairs_up", "obstacles"):
        assert name in out.stdout
    assert "weight" in out.stdout and "upright" in out.stdout


def test_unknown_flag_is_an_error() -> None:
    out = run("demo", "--mjx-envz", "2")
    assert out.returncode != 0
    assert "mjx-envz" in out.stderr


def test_unbuilt_subcommand_says_which_issue() -> None:
    out = run("student")
    assert out.returncode != 0
    assert "issue 4" in out.stderr


def test_eval_with_a_missing_checkpoint_is_one_line(tmp_path: pathlib.Path) -> None:
    out = run("eval", "--policy", str(tmp_path / "nope"))
    assert out.returncode != 0
    last = out.stderr.strip().splitlines()[-1]
    assert "no checkpoint at" in last and "config.json" in last and "Traceback" not in out.stderr


def test_eval_with_a_bad_height_map_is_one_line(tmp_path: pathlib.Path) -> None:
    import numpy as np

    np.save(tmp_path / "map.npy", np.full((40, 40), np.nan))
    out = run("eval", "--policy", "zero", "--terrain-file", str(tmp_path / "map.npy"))
    assert out.returncode != 0
    assert "NaN or infinite" in out.stderr and "Traceback" not in out.stderr


@pytest.mark.slow
def test_eval_zero_policy_writes_reports(tmp_path: pathlib.Path) -> None:
    out = run(
        "eval",
        "--policy",
        "zero",
        "--levels",
        "0",
        "--seeds",
        "1",
        "--terrains",
        "flat",
        "stairs_up",
        "--out-dir",
        str(tmp_path),
        "--workers",
        "1",
        "--nominal",
    )
    assert out.returncode == 0, out.stderr[-2000:]
    assert {p.name for p in tmp_path.iterdir()} >= {"suite.json", "suite.csv", "success.png"}
