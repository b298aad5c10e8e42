"""What a resumed DAgger run may change."""

from __future__ import annotations

import pathlib

import pytest

from student import resume
from student.config import DaggerConfig, StudentRun


@pytest.mark.parametrize("schedule, allowed", [("indicator", True), ("linear", False)])
def test_resume_may_extend_a_run_except_under_the_linear_schedule(
    schedule: str, allowed: bool, tmp_path: pathlib.Path
) -> None:
    def cfg(n: int) -> StudentRun:
        return StudentRun(dagger=DaggerConfig(beta_schedule=schedule, iterations=n), run_dir=str(tmp_path))

    if allowed:
        resume.check_config(cfg(5), cfg(3), tmp_path)  # more iterations: no error
    else:  # linear beta_i = 1 - (i - 1) / (N - 1): a new N would change the schedule mid-run
        with pytest.raises(SystemExit, match="dagger.iterations differ"):
            resume.check_config(cfg(5), cfg(3), tmp_path)
    with pytest.raises(SystemExit, match="dagger.learning_rate differ"):  # never what an iteration computes
        resume.check_config(StudentRun(dagger=DaggerConfig(learning_rate=1e-3)), StudentRun(), tmp_path)
