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
    out = run("eval")
    assert out.returncode != 0
    assert "issue 5" in out.stderr
