"""What a resumed DAgger run may change."""

from __future__ import annotations

import pathlib

import pytest

from student import dagger, resume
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


def test_a_state_saved_before_the_disagreement_field_still_restores() -> None:
    """Buffers saved without Segments.priority (older runs) restore with zeros there, as the uniform fit they
    ran needs no priorities."""
    import flax.serialization
    import numpy as np

    from student import buffer
    from student.resume import with_priorities

    buf = buffer.empty(3, 2, 4, 5, 2, 1)
    saved = {k: flax.serialization.to_state_dict(buf) for k in ("buffer", "holdout")}
    saved["regret"] = {"0": flax.serialization.to_state_dict(buf)}
    for d in (saved["buffer"], saved["holdout"], saved["regret"]["0"]):
        del d["data"]["priority"]
    restored = with_priorities(saved)
    for d in (restored["buffer"], restored["holdout"], restored["regret"]["0"]):
        back = flax.serialization.from_state_dict(buf, d)
        np.testing.assert_array_equal(np.asarray(back.data.priority), np.zeros((3, 4), np.float32))


def test_resuming_on_another_backend_says_when_auto_changes_the_fit_dtype() -> None:
    """dagger.fit_dtype auto is bfloat16 on a GPU and float32 on a CPU: a run moved between them is told."""
    gpu_run = {"rows": [{"iteration": 0, "fit/bfloat16": 1.0}]}
    on_cpu = dagger.fit_in_bfloat16(StudentRun().dagger.fit_dtype, "cpu")  # (auto, as make_dagger resolves it)
    note = resume.fit_dtype_note(gpu_run, on_cpu, "cpu")
    assert note is not None and "fits so far were bfloat16, its next ones will be float32" in note
    assert resume.fit_dtype_note(gpu_run, True, "gpu") is None  # the same resolution: nothing to say
    assert resume.fit_dtype_note({"rows": [{"iteration": 0}]}, on_cpu, "cpu") is None  # before the record
    explicit = dagger.fit_in_bfloat16(DaggerConfig(fit_dtype="bfloat16").fit_dtype, "cpu")
    assert resume.fit_dtype_note(gpu_run, explicit, "cpu") is None
