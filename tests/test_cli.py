"""train.py end to end, as a user runs it."""

from __future__ import annotations

import pathlib
import subprocess

import pytest

from tests.helpers import train_cli, train_main

ROOT = pathlib.Path(__file__).parents[1]


def run(*args: str, timeout: int = 600) -> subprocess.CompletedProcess:
    return train_cli(*args, timeout=timeout)


@pytest.mark.slow
def test_demo_without_a_teacher_tours_the_env(
    tmp_path: pathlib.Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture
) -> None:
    """The demo's fallback, in-process and in the test env, whose compiled programs come from JAX's cache (through
    the CLI in the rough env it would compile its own, ~4x longer on 2 cores); `train.py demo` itself is run end to
    end by the next test."""
    import envs.tour
    from pipeline import demo
    from tests.helpers import smoke_config

    real = envs.tour.tour
    monkeypatch.setattr(envs.tour, "tour", lambda: real(smoke_config()))
    demo.run(tmp_path)
    out = capsys.readouterr().out
    assert "No shipped teacher" in out
    for name in ("flat", "stairs_up", "obstacles"):
        assert name in out
    assert "weight" in out and "upright" in out


@pytest.mark.slow
def test_demo_distils_and_compares(demo_run: tuple, tmp_path: pathlib.Path) -> None:
    """The main job with a (random-weight) teacher on the smoke env: DAgger on the CPU, then the comparison (the
    `demo_run` fixture runs it, tests/conftest.py). (The demo's DAgger is not the smoke preset's, so it compiles
    programs of its own: ~60 s on 2 cores. The preset's fresh student, 3,072 env steps with a short history, fell
    in all 21 episodes of the demo's suite at 29% of the teacher's progress; the demo's own, 4,800 steps with the
    default network, walks 87% of it, 2026-12-17.)"""
    out, root = demo_run
    assert "no shipped student" in out.stdout and "fresh student" in out.stdout
    assert (root / "demo" / "eval" / "suite.json").is_file()
    assert (root / "demo" / "student" / ".lbc-demo").is_file()  # so the next demo may replace it
    # A student/ the demo did not make (e.g. --out-dir runs, beside a real run) is never removed.
    (tmp_path / "other" / "student").mkdir(parents=True)
    (tmp_path / "other" / "student" / "resume.json").write_text("{}")
    out = train_main("demo", "--checkpoints", str(root / "ckpts"), "--out-dir", str(tmp_path / "other"))
    assert out.returncode != 0 and "not an earlier demo's student" in out.stderr, out.stderr[-1500:]
    assert (tmp_path / "other" / "student" / "resume.json").is_file()


def test_unknown_flag_is_an_error() -> None:
    out = train_main("demo", "--mjx-envz", "2")
    assert out.returncode != 0
    assert "mjx-envz" in out.stderr


def test_eval_with_a_missing_checkpoint_is_one_line(tmp_path: pathlib.Path) -> None:
    out = run("eval", "--policy", str(tmp_path / "nope"))
    assert out.returncode != 0
    last = out.stderr.strip().splitlines()[-1]
    assert "no checkpoint at" in last and "config.json" in last and "Traceback" not in out.stderr


def test_eval_with_a_bad_height_map_is_one_line(tmp_path: pathlib.Path) -> None:
    import numpy as np

    np.save(tmp_path / "map.npy", np.full((40, 40), np.nan))
    out = train_main("eval", "--policy", "zero", "--terrain-file", str(tmp_path / "map.npy"))
    assert out.returncode != 0
    assert "NaN or infinite" in out.stderr and "Traceback" not in out.stderr


@pytest.mark.slow
def test_eval_writes_reports(tmp_path: pathlib.Path, dummy_teacher: pathlib.Path) -> None:
    """`train.py eval` of a checkpoint and the standing policy in C MuJoCo and MJX, in the checkpoint's env. The
    suite and env are those of tests/evaluation/test_runner.py's MJX test, whose compiled programs JAX's cache holds."""
    out = run(
        "eval",
        "--policy",
        str(dummy_teacher),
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
        "--also-mjx",
    )
    assert out.returncode == 0, out.stderr[-2000:]
    assert {p.name for p in tmp_path.iterdir()} >= {"suite.json", "suite.csv", "success.png", "sim2sim.csv"}
    assert "Sim-to-sim gap" in out.stdout and "teacher" in out.stdout and "zero" in out.stdout


def test_eval_names_what_differs_between_the_policies_env_configs(
    tmp_path: pathlib.Path, capsys: pytest.CaptureFixture
) -> None:
    """Policies are compared in the first one's env; a second trained in other physics is named, not hidden."""
    import json
    import shutil

    from pipeline.policies import policy_factories

    other = tmp_path / "teacher_10ms"
    shutil.copytree(ROOT / "checkpoints" / "teacher", other)
    config = json.loads((other / "config.json").read_text())
    config["run"]["env"]["physics"]["timestep"] = 0.01
    (other / "config.json").write_text(json.dumps(config))
    env_cfg, factories = policy_factories((str(ROOT / "checkpoints" / "teacher"), str(other)))
    assert env_cfg.physics.timestep == 0.005 and len(factories) == 2
    note = capsys.readouterr().out
    assert "physics.timestep" in note and str(other) in note


def test_eval_checks_each_policy_on_the_observations_it_reads(tmp_path: pathlib.Path) -> None:
    """A teacher with another height scan is refused in the evaluation env (it reads the privileged observation);
    a student of such a teacher is not (it reads only the proprioception, whose layout is the same)."""
    import dataclasses
    import json
    import shutil

    from envs import observations
    from pipeline.policies import policy_factories
    from teacher import checkpoint, transfer

    near, wide = tmp_path / "near", ROOT / "checkpoints" / "v2"  # (v2: the teacher of the 17-column scan)
    saved, _ = checkpoint.read_config(wide / "teacher")
    run = dataclasses.replace(saved, env=dataclasses.replace(saved.env, height_scan_x=(-0.3, 0.3, 7)))
    columns = transfer.subset_columns(saved.env, run.env)
    params = checkpoint.load_teacher(wide / "teacher").params
    proprio = observations.sizes(run.env)["proprio"]
    checkpoint.save(near / "teacher", run, transfer.select_columns(params, columns, proprio), {"env_steps": 0})
    shutil.copytree(wide / "student", near / "student")  # (as if distilled from that teacher)
    config = json.loads((near / "student" / "config.json").read_text())
    config["teacher_run"]["env"]["height_scan_x"] = [-0.3, 0.3, 7]
    (near / "student" / "config.json").write_text(json.dumps(config))
    (near / "student" / "obs_layout.json").write_bytes(observations.layout_json(run.env))
    _, factories = policy_factories((str(wide / "teacher"), str(near / "student")))
    assert len(factories) == 2
    refused = r"near/teacher was trained on privileged observation layout .*height_scan', 77"
    with pytest.raises(SystemExit, match=refused):
        policy_factories((str(wide / "teacher"), str(near / "teacher")))


def test_eval_names_policies_of_one_directory_name_by_their_paths(tmp_path: pathlib.Path) -> None:
    """Two runs' `best/` are told apart in the reports; a unique directory name stays short."""
    import shutil

    from pipeline.policies import policy_factories

    paths = []
    for run in ("a", "b"):
        shutil.copytree(ROOT / "checkpoints" / "teacher", tmp_path / run / "best")
        paths.append(str(tmp_path / run / "best"))
    _, factories = policy_factories((*paths, str(ROOT / "checkpoints" / "teacher"), "zero"))
    assert list(factories) == [*paths, "teacher", "zero"]


def test_help_prints_no_import_noise() -> None:
    """mujoco.mjx and brax print "Failed to import warp" at their first import without warp-lang; envs/__init__.py
    silences it (envs/_quiet_mjx.py), so no command (here --help, which imports every subcommand's config) shows it."""
    out = train_cli("student", "--help", timeout=120)
    assert out.returncode == 0 and "--num-envs" in out.stdout
    assert "Failed to import" not in out.stdout + out.stderr


def test_a_run_directory_that_cannot_be_created_is_one_line(tmp_path: pathlib.Path) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    for command in ("teacher", "student"):
        args = (command, "--smoke", "--run-dir", str(blocker / "run"))
        if command == "student":
            args += ("--teacher", str(ROOT / "checkpoints" / "teacher"))
        out = train_main(*args)
        assert out.returncode != 0 and "Traceback" not in out.stderr, out.stderr[-1500:]
        assert out.stderr.strip().count("\n") == 0 and f"--run-dir {blocker / 'run'}" in out.stderr
