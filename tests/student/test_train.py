"""`train.py student --smoke` from the dummy teacher (the `distilled` fixture, tests/conftest.py): what the loop
writes, compiles and learns."""

from __future__ import annotations

import hashlib
import json
import pathlib

import jax
import numpy as np
import pytest

from student import checkpoint as student_ckpt
from student import report
from student.segments import CLASSES
from tests.helpers import DISTILL_ITERATIONS

pytestmark = pytest.mark.slow


def test_the_cli_run_writes_its_outputs(distilled: dict) -> None:
    files = {p.name for p in distilled["dir"].iterdir()}
    assert files >= {"best", "final", "metrics.csv", "summary.json", "resume.json", "dagger.png"}
    assert len(distilled["rows"]) == DISTILL_ITERATIONS + 1  # row 0 scores the initial student


def test_the_loops_programs_compile_once(distilled: dict) -> None:
    # student/train.py's compile_programs compiles them all at once (in parallel, each call waiting for its own);
    # a loop call that compiled again would mean the shapes given to those compiles differ from the loop's, or a
    # call did not wait, and the start-up saving is lost.
    # (The CLI run logs every compile, JAX_LOG_COMPILES=1; a program loaded from JAX's cache is logged the same way.)
    for name in ("init", "collect", "fit", "task_rollout", "split"):
        assert distilled["compiled"][name] == 1, (name, distilled["compiled"])
    rows = distilled["rows"]
    total = float(rows[0]["time/compile_s"])
    each = {k: float(v) for k, v in rows[0].items() if k.startswith("time/compile/")}
    assert {"time/compile/collect_s", "time/compile/task_s", "time/compile/fit_s"} <= set(each)
    assert 0 < max(each.values()) <= total  # (the programs compile side by side: the longest bounds the whole)
    assert float(rows[0]["fit/bfloat16"]) == 0.0  # (dagger.fit_dtype auto on a CPU: float32)
    for r in rows[1:]:
        parts = sum(float(r[k]) for k in ("time/collect_s", "time/fit_s", "time/eval_s"))
        assert 0 < parts <= float(r["wall_clock_s"])


def test_loss_falls_and_the_student_changes(distilled: dict) -> None:
    rows = distilled["rows"][1:]  # row 0 scores the initial student
    held = [float(r["loss/heldout"]) for r in rows]
    on_policy = [float(r["loss/on_policy"]) for r in rows]
    assert held[-1] < 0.7 * on_policy[0], (on_policy, held)
    first = student_ckpt.load_student(distilled["dir"] / "iterate_001").params
    final = student_ckpt.load_student(distilled["dir"] / "final").params
    changed = [
        not np.array_equal(np.asarray(a), np.asarray(b))
        for a, b in zip(jax.tree.leaves(first.network), jax.tree.leaves(final.network))
    ]
    assert all(changed)


def test_teacher_is_bit_identical(distilled: dict, dummy_teacher: pathlib.Path) -> None:
    after = hashlib.sha256((dummy_teacher / "params.msgpack").read_bytes()).hexdigest()
    assert after == distilled["teacher_hash"]


def test_teacher_action_fraction_follows_beta(distilled: dict) -> None:
    rows = distilled["rows"][1:]
    fractions = [float(r["rollout/teacher_action_fraction"]) for r in rows]
    # exponential schedule, p = 0.3: beta = 1, 0.3, 0.09; 4 envs x 64 steps = 256 draws (sd <= 0.029)
    np.testing.assert_allclose(fractions, [1.0, 0.3, 0.09], atol=0.1)
    assert fractions[0] == 1.0


def test_best_iterate_is_the_best_scored_one(distilled: dict) -> None:
    rows = distilled["rows"]
    floats = [{k: float(v) for k, v in r.items() if k.startswith("task/") or k == "iterate"} for r in rows]
    teacher = json.loads((distilled["dir"] / report.TEACHER_TASK).read_text())  # the teacher's own rollout
    best = int(report.best_iterate(floats, teacher)["iterate"])
    assert all(r["task/falls_per_minute"] >= 0 for r in floats)
    assert all(0 <= r[f"task/success_{n}"] <= 1 for r in floats for n in CLASSES)
    assert [teacher[f"task/envs_{n}"] for n in CLASSES] == [1, 1, 1, 1, 0, 0]  # 4 envs: the first four classes
    assert teacher["task/reward_per_step"] != floats[0]["task/reward_per_step"]  # it drove, not the student
    assert distilled["summary"]["best_iterate"] == best
    best_params = (distilled["dir"] / "best" / "params.msgpack").read_bytes()
    assert best_params == (distilled["dir"] / f"iterate_{best:03d}" / "params.msgpack").read_bytes()
    summary = json.loads((distilled["dir"] / "summary.json").read_text())
    assert np.asarray(summary["loss_matrix"]).shape == (3, 4)  # D_1..D_3 x iterates 1..4
    assert summary["success_by_class"]["lateral"]["teacher"] == teacher["task/success_lateral"]
    assert (distilled["dir"] / "dagger.png").is_file()


def test_checkpoint_round_trip(distilled: dict) -> None:
    loaded = student_ckpt.load_student(distilled["dir"] / "final")
    history = jax.random.normal(jax.random.PRNGKey(0), (3, 8, 45))
    a1, z1 = loaded.apply(loaded.params, history)
    again = student_ckpt.load_student(distilled["dir"] / "final")
    a2, z2 = again.apply(again.params, history)
    np.testing.assert_array_equal(np.asarray(a1), np.asarray(a2))
    assert a1.shape == (3, 12) and z1.shape == (3, 8) and loaded.kind == "student"
