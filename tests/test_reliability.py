"""Reliability (docs/reliability.md): bad input gets a clear error, an interrupted run loses nothing, failures
are caught.

Each case runs the real CLI (`train.main` in this process where it ends before compiling, else `python train.py`) or
API and checks the message and the files on disk.
"""

from __future__ import annotations

import csv
import dataclasses
import hashlib
import json
import os
import pathlib
import signal
import subprocess
import sys
import textwrap

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs
from common import checkpoint as io
from common.errors import CheckpointError, ConfigError
from student import checkpoint as student_ckpt
from teacher import checkpoint as teacher_ckpt
from teacher.config import TeacherRun
from tests.helpers import lowerings, train_cli, train_main

ROOT = pathlib.Path(__file__).parents[1]
ENV = {**os.environ, "JAX_PLATFORMS": "cpu"}


def tree_hash(path: pathlib.Path) -> dict[str, str]:
    return {
        str(p.relative_to(path)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(path.rglob("*"))
        if p.is_file()
    }


# 1, 2: missing and corrupt checkpoints -------------------------------------------------------------------


def test_missing_checkpoint_is_one_line_naming_the_path_and_contents(tmp_path: pathlib.Path) -> None:
    for args in (("eval", "--policy", str(tmp_path / "nope")), ("student", "--teacher", str(tmp_path / "nope"))):
        out = train_main(*args)
        assert out.returncode != 0 and "Traceback" not in out.stderr
        assert str(tmp_path / "nope") in out.stderr and "config.json" in out.stderr


@pytest.mark.slow
def test_corrupt_checkpoints_are_clear_errors_and_touch_nothing(
    teacher_run_dir: pathlib.Path, tmp_path: pathlib.Path
) -> None:
    import shutil

    cases = {
        "truncated params": lambda p: (p / "params.msgpack").write_bytes((p / "params.msgpack").read_bytes()[:100]),
        "missing json": lambda p: (p / "config.json").unlink(),
        "other version": lambda p: (p / "config.json").write_text(
            json.dumps({**json.loads((p / "config.json").read_text()), "format_version": 0})
        ),
        "garbage json": lambda p: (p / "obs_layout.json").write_text("{not json"),
    }
    expected = {
        "truncated params": "corrupt",
        "missing json": "missing config.json",
        "other version": "format version 0",
        "garbage json": "unreadable",
    }
    for name, damage in cases.items():
        ckpt = tmp_path / name.replace(" ", "_")
        shutil.copytree(teacher_run_dir / "checkpoint_000002", ckpt)
        damage(ckpt)
        before = tree_hash(tmp_path)
        with pytest.raises(CheckpointError, match=expected[name]):
            teacher_ckpt.load_teacher(ckpt)
        out = train_main("eval", "--policy", str(ckpt), "--levels", "0", "--seeds", "1")
        assert out.returncode != 0 and "Traceback" not in out.stderr and expected[name] in out.stderr, name
        assert tree_hash(tmp_path) == before, f"{name}: loading changed files on disk"


# 3: layout and action-size mismatches -----------------------------------------------------------------------


def test_teacher_layout_differing_from_the_env_names_both() -> None:
    from student.dagger import check_teacher_matches_env

    run = TeacherRun(env=envs.smoke())
    _, params = teacher_ckpt.template(run)
    other = dataclasses.replace(envs.smoke(), height_scan_x=(-0.5, 0.5, 11))
    teacher = teacher_ckpt.Teacher(
        run=run,
        layout=envs.observations.layout_record(run.env),
        params=params,
        policy=None,
        latent=None,
        policy_params=None,
    )
    with pytest.raises(SystemExit) as err:
        check_teacher_matches_env(teacher, other, "T")
    message = str(err.value)
    assert "('height_scan', 187)" in message and "('height_scan', 121)" in message


def test_action_size_mismatch_is_caught_at_load(tmp_path: pathlib.Path) -> None:
    """A student checkpoint whose network does not produce the env's 12 actions does not load silently."""
    run = TeacherRun(env=envs.smoke())
    _, params = teacher_ckpt.template(run)
    path = teacher_ckpt.save(tmp_path / "t", run, params, {})
    head = params.network["params"]["policy"]
    last = sorted(head)[-1]
    bad = {
        **params.network["params"],
        "policy": {**head, last: {"kernel": head[last]["kernel"][:, :6], "bias": head[last]["bias"][:6]}},
    }
    import flax.serialization

    (path / "params.msgpack").write_bytes(flax.serialization.to_bytes(params.replace(network={"params": bad})))
    with pytest.raises(CheckpointError, match="does not match its config"):
        teacher_ckpt.load_teacher(path)


# 4, 5: invalid values and unknown keys fail before compilation -------------------------------------------


@pytest.mark.parametrize(
    "args, field",
    [
        (("teacher", "--num-envs", "0"), "num_envs"),
        (("teacher", "--num-envs", "10", "--ppo.num-minibatches", "7"), "ppo.num_minibatches"),
        (("student", "--teacher", "T", "--dagger.beta-p", "1.5"), "dagger.beta_p"),
        (("teacher", "--env.ctrl-dt", "0.013"), "ctrl_dt"),
    ],
)
def test_invalid_values_name_the_field_before_compiling(args: tuple, field: str, tmp_path: pathlib.Path) -> None:
    if args[0] == "student":  # a real teacher path so the error is about beta, not the path
        run = TeacherRun(env=envs.smoke())
        _, params = teacher_ckpt.template(run)
        teacher_ckpt.save(tmp_path / "T", run, params, {})
        args = tuple(str(tmp_path / "T") if a == "T" else a for a in args)
    before = lowerings()
    out = train_main(*args, "--run-dir", str(tmp_path / "run"))
    assert out.returncode != 0 and field in out.stderr and "Traceback" not in out.stderr, out.stderr[-1500:]
    assert lowerings() == before, "the error came after a JAX program was compiled"


def test_a_new_run_refuses_a_directory_with_an_earlier_runs_checkpoints(
    teacher_run_dir: pathlib.Path, tmp_path: pathlib.Path
) -> None:
    from student import train as student_train
    from student.config import StudentRun
    from teacher import train as teacher_train

    student_dir = tmp_path / "student"
    student_dir.mkdir()
    (student_dir / "resume.json").write_text("{}")
    teacher = str(teacher_run_dir / "checkpoint_000002")
    for run_dir, start in (
        (teacher_run_dir, lambda: teacher_train.run(TeacherRun(smoke=True, run_dir=str(teacher_run_dir)))),
        (student_dir, lambda: student_train.run(StudentRun(teacher=teacher, smoke=True, run_dir=str(student_dir)))),
    ):
        before, programs = tree_hash(run_dir), lowerings()
        with pytest.raises(SystemExit, match=f"{run_dir} holds an earlier run .*--resume"):
            start()  # (train.py prints a SystemExit's message as one line, without a traceback)
        assert lowerings() == programs, "the error came after a JAX program was compiled"
        assert tree_hash(run_dir) == before


def test_a_resumed_run_with_another_config_names_the_fields_before_compiling(
    teacher_run_dir: pathlib.Path, tmp_path: pathlib.Path
) -> None:
    import shutil

    from common import configio
    from student import train as student_train
    from student.config import StudentRun
    from teacher import train as teacher_train

    teacher_dir = tmp_path / "teacher"
    shutil.copytree(teacher_run_dir, teacher_dir)
    student_dir = tmp_path / "student"
    student_dir.mkdir()
    ckpt = str(teacher_run_dir / "checkpoint_000002")
    saved, _ = student_train.resolve(StudentRun(teacher=ckpt, smoke=True, run_dir=str(student_dir)))
    meta = {"config": configio.to_dict(saved), "format_version": io.FORMAT_VERSION}  # (what read_meta reads)
    (student_dir / "resume.json").write_text(json.dumps(meta))
    for run_dir, start in (
        (teacher_dir, lambda: teacher_train.run(TeacherRun(smoke=True, run_dir=str(teacher_dir), resume=True, seed=5))),
        (
            student_dir,
            lambda: student_train.run(
                StudentRun(teacher=ckpt, smoke=True, run_dir=str(student_dir), resume=True, seed=5)
            ),
        ),
    ):
        before, programs = tree_hash(run_dir), lowerings()
        with pytest.raises(SystemExit, match="--resume: seed differ"):
            start()
        assert lowerings() == programs, "the error came after a JAX program was compiled"
        assert tree_hash(run_dir) == before


def test_unknown_flags_and_keys_are_errors() -> None:
    out = train_main("teacher", "--ppo.num-env", "8")
    assert out.returncode != 0 and "num-env" in out.stderr
    from common.configio import from_dict

    with pytest.raises(ConfigError, match="unknown key"):
        from_dict(TeacherRun, {"seed": 1, "sede": 2})


# 7: a failing write leaves the previous checkpoint valid -------------------------------------------------


@pytest.mark.slow
def test_disk_full_during_a_save_keeps_the_previous_checkpoint(tmp_path: pathlib.Path, monkeypatch) -> None:
    from teacher import train as teacher_train

    written: list[str] = []  # files written through the patched function before the disk "filled"
    real = io._fsync_write

    def full_disk(path: pathlib.Path, data: bytes) -> None:
        if "checkpoint_000002" in str(path):
            raise OSError(28, "No space left on device")
        written.append(pathlib.Path(path).name)
        real(path, data)

    monkeypatch.setattr(io, "_fsync_write", full_disk)
    with pytest.raises(SystemExit, match="No space left on device.*checkpoint_000001 is intact"):
        teacher_train.run(TeacherRun(smoke=True, run_dir=str(tmp_path)))
    assert io.latest(tmp_path).name == "checkpoint_000001"
    # Checkpoint 1 and its LATEST pointer went through the patched writer, so checkpoint 2's files did too.
    assert {"params.msgpack", "config.json"} <= set(written) and any(n.startswith(".LATEST") for n in written)
    assert not (tmp_path / "checkpoint_000002").exists()
    teacher_ckpt.load_teacher(tmp_path / "checkpoint_000001")


# 8: NaN during training ------------------------------------------------------------------------------------


@pytest.mark.slow
def test_nan_stops_training_and_names_the_last_good_checkpoint(tmp_path: pathlib.Path, monkeypatch) -> None:
    from teacher import train as teacher_train

    real_jit = jax.jit

    def jit(fn, **kw):  # the smoke run's own compiled update (JAX's cache has it), fed a NaN learning rate at update 2
        compiled = real_jit(fn, **kw)
        if getattr(fn, "__qualname__", "") != "make_train.<locals>.update":
            return compiled
        calls = {"n": 0}

        def update(ts, env_state, key):
            calls["n"] += 1
            if calls["n"] == 2:
                ts = ts.replace(learning_rate=jnp.full_like(ts.learning_rate, jnp.nan))
            return compiled(ts, env_state, key)

        return update

    monkeypatch.setattr(teacher_train.jax, "jit", jit)
    with pytest.raises(SystemExit, match="NaN or inf .* update 2.*checkpoint_000001"):
        teacher_train.run(TeacherRun(smoke=True, run_dir=str(tmp_path)))
    assert io.latest(tmp_path).name == "checkpoint_000001"
    loaded = teacher_ckpt.load_teacher(tmp_path / "checkpoint_000001")
    assert all(np.isfinite(np.asarray(x)).all() for x in jax.tree.leaves(loaded.params))


# 9: SIGKILL during a checkpoint write ---------------------------------------------------------------------


@pytest.mark.slow
def test_sigkill_during_a_save_keeps_the_previous_checkpoint_and_resume_continues(
    teacher_run_dir: pathlib.Path, tmp_path: pathlib.Path
) -> None:
    import shutil

    run_dir = tmp_path / "run"
    shutil.copytree(teacher_run_dir, run_dir)
    # A process that writes checkpoint 3 the way the training loop does (teacher/train.py's save_checkpoint: the
    # directory, then LATEST), its file writes slowed so it can be killed between them. (It saves checkpoint 2's
    # weights under the next name instead of training an update first: the write is what is under test, and a
    # training process would spend ~40 s on the CPU tracing and loading its programs before it got there.)
    script = textwrap.dedent(f"""
        import pathlib, time
        from common import checkpoint as io
        from teacher import checkpoint
        run_dir = pathlib.Path({str(run_dir)!r})
        run, _ = checkpoint.read_config(run_dir / "checkpoint_000002")
        params = checkpoint.read_params(run_dir / "checkpoint_000002", run)
        real = io._fsync_write
        def slow(path, data):
            real(path, data)
            print("WRITING", flush=True)
            time.sleep(60)
        io._fsync_write = slow
        checkpoint.save(run_dir / "checkpoint_000003", run, params, {{"update": 3}})
        io.point_latest(run_dir, "checkpoint_000003")
    """)
    proc = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True, env=ENV, cwd=ROOT)
    for line in proc.stdout:
        if "WRITING" in line:
            break
    os.kill(proc.pid, signal.SIGKILL)
    assert proc.wait() == -signal.SIGKILL  # killed mid-save, not finished
    assert io.latest(run_dir).name == "checkpoint_000002"
    assert not (run_dir / "checkpoint_000003").exists()
    teacher_ckpt.load_teacher(run_dir / "checkpoint_000002")
    # `train.py teacher --resume`, as a user continues a killed run
    out = train_cli("teacher", "--smoke", "--run-dir", str(run_dir), "--resume", "--total-steps", "96")
    assert out.returncode == 0, out.stderr[-3000:]
    assert "resumed from" in out.stdout and io.latest(run_dir).name == "checkpoint_000003"


# 10: resume determinism ------------------------------------------------------------------------------------


@pytest.mark.slow
def test_teacher_resume_gives_the_uninterrupted_parameters(
    teacher_run_dir: pathlib.Path, tmp_path: pathlib.Path
) -> None:
    import shutil

    from teacher import train as teacher_train

    straight = tmp_path / "straight"
    teacher_train.run(TeacherRun(smoke=True, run_dir=str(straight), total_steps=96))
    resumed = tmp_path / "resumed"
    shutil.copytree(teacher_run_dir, resumed)  # stopped after update 2
    # As if a run had written checkpoint 3 and logged update 3, then died before pointing LATEST at it: the
    # resumed run must replace both (the stale directory of that name, holding checkpoint 1's weights, is set aside).
    shutil.copytree(resumed / "checkpoint_000001", resumed / "checkpoint_000003")
    with open(resumed / "metrics.csv") as f:
        header = next(csv.reader(f))
    with open(resumed / "metrics.csv", "a", newline="") as f:
        csv.writer(f).writerow(["3" if c == "update" else "-1" for c in header])
        f.write("3.0,0.1")  # and a row cut short by the kill
    teacher_train.run(TeacherRun(smoke=True, run_dir=str(resumed), total_steps=96, resume=True))
    updates = [r["update"] for r in csv.DictReader((resumed / "metrics.csv").read_text().splitlines())]
    assert updates == [r["update"] for r in csv.DictReader((straight / "metrics.csv").read_text().splitlines())]
    assert (resumed / "stale" / "checkpoint_000003" / "params.msgpack").is_file()  # moved, not deleted
    a = teacher_ckpt.read_params(
        straight / "checkpoint_000003", teacher_ckpt.read_config(straight / "checkpoint_000003")[0]
    )
    b = teacher_ckpt.read_params(
        resumed / "checkpoint_000003", teacher_ckpt.read_config(resumed / "checkpoint_000003")[0]
    )
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)):
        np.testing.assert_allclose(np.asarray(x), np.asarray(y), rtol=1e-5, atol=1e-6)


@pytest.mark.slow
def test_student_resume_gives_the_uninterrupted_parameters(
    dummy_teacher: pathlib.Path, distilled: dict, tmp_path: pathlib.Path
) -> None:
    import shutil

    from student import train as student_train
    from tests.helpers import distill_run

    straight, resumed = distilled["dir"], tmp_path / "resumed"  # the first is only read

    def run(iterations: int, resume: bool = False) -> None:
        student_train.run(distill_run(dummy_teacher, resumed, iterations=iterations, resume=resume))

    def scores(run_dir: pathlib.Path) -> list[float]:
        """Each iterate's task score in the run's metrics.csv, checked against the iterates' own metrics.json."""
        rows = list(csv.DictReader((run_dir / "metrics.csv").read_text().splitlines()))
        out = [float(r["task/reward_per_step"]) for r in rows]
        saved = [json.loads((run_dir / f"iterate_{j:03d}" / "metrics.json").read_text()) for j in (1, 2, 3, 4)]
        assert out == [m["task/reward_per_step"] for m in saved]  # the iterates' metrics.json have them too
        return out

    # The uninterrupted run is the `distilled` one (`train.py student --smoke`, 3 iterations; tests/conftest.py),
    # whose compiled programs these in-process runs load from JAX's cache. The preset scores 2 iterates per
    # rollout, so both runs score iterates 1, 2 in one rollout and 3, 4 in another, and each iterate's score must
    # match exactly. (Scored alone instead, an iterate's chaotic rollout can drift by a percent from the same
    # rollout batched with another: the vmapped program's floating-point order differs, and on some CPUs that
    # showed.)
    assert len(distilled["rows"]) == 4  # the sequence below is built for a 3-iteration run: iterates 1..4
    run(2)  # iterates 1, 2 scored in one rollout; 3 alone (padded) at the end
    # As if a run had saved iterate 4 and died before its resume state: resume must write iterate 4 anew.
    shutil.copytree(resumed / "iterate_001", resumed / "iterate_004")
    # As if the run had been killed before iterate 3 was scored: resume must score it from its saved params.
    meta_path = resumed / "resume.json"
    meta = json.loads(meta_path.read_text())
    meta["rows"][-1] = {k: v for k, v in meta["rows"][-1].items() if not k.startswith("task/")}
    meta_path.write_text(json.dumps(meta))
    run(3, resume=True)  # iterates 3 and 4 in one rollout
    assert (resumed / "stale" / "iterate_004").is_dir()  # the stale one, moved aside
    a = student_ckpt.load_student(straight / "final").params
    b = student_ckpt.load_student(resumed / "final").params
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)):
        np.testing.assert_allclose(np.asarray(x), np.asarray(y), rtol=1e-5, atol=1e-6)
    # Batched scoring gives each iterate the score of its own rollout, also when a resume rescored it.
    np.testing.assert_allclose(scores(resumed), scores(straight), rtol=1e-5, atol=1e-7)
