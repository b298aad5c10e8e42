"""`train.py export`: ONNX and .npz files of every checkpoint kind give the JAX policy's actions on observations
recorded in the C twin (1e-5), carry their deploy contract, and are scored by `train.py eval` through
onnxruntime / NumPy; a bad file is a one-line error."""

from __future__ import annotations

import dataclasses
import json
import pathlib

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from envs.contract import contract as env_contract
from evaluation.exported import ExportedPolicy, read_contract
from pipeline.export import export
from student import checkpoint as student_ckpt
from student.checkpoint import load_student
from teacher.checkpoint import load_teacher, read_config
from tests.helpers import train_main, twin_observations

CHECKPOINTS = pathlib.Path(__file__).parents[2] / "checkpoints"
OURS = env_contract(read_config(CHECKPOINTS / "teacher")[0].env, "privileged")  # the shipped checkpoints' env


@pytest.fixture(scope="module")
def recorded() -> dict[str, np.ndarray]:
    return twin_observations(load_teacher(CHECKPOINTS / "teacher"), steps=80)


@pytest.fixture(scope="module")
def student_onnx(tmp_path_factory) -> pathlib.Path:
    """The shipped student exported once for the tests that read it (an ONNX export takes 20-40 s here)."""
    return export(CHECKPOINTS / "student", tmp_path_factory.mktemp("export") / "student.onnx")


def _histories(proprio: np.ndarray, frames: int) -> np.ndarray:
    """Every step's history window [steps * envs, frames, p], the first frame repeated before the start."""
    padded = np.concatenate([np.repeat(proprio[:1], frames - 1, axis=0), proprio])
    windows = np.stack([padded[t : t + frames] for t in range(len(proprio))])  # [steps, frames, envs, p]
    return windows.transpose(0, 2, 1, 3).reshape(-1, frames, proprio.shape[-1])


@pytest.mark.parametrize("kind", ["teacher", "student", "bc", "gru/student"])
@pytest.mark.parametrize("suffix", [".onnx", ".npz"])
def test_exported_files_give_the_jax_policys_actions(kind: str, suffix: str, recorded, student_onnx, tmp_path) -> None:
    out = (
        student_onnx
        if (kind, suffix) == ("student", ".onnx")
        else export(CHECKPOINTS / kind, tmp_path / f"{kind}{suffix}")
    )
    policy = ExportedPolicy(out, OURS)
    if kind == "teacher":
        obs = recorded["privileged"].reshape(-1, recorded["privileged"].shape[-1])
        want = np.asarray(load_teacher(CHECKPOINTS / kind).policy(jnp.asarray(obs)))
    else:
        student = load_student(CHECKPOINTS / kind)
        # both encoders go through the exporters: `gru/student` is a GRU, the other students TCNs
        assert student.run.network.encoder == ("gru" if kind.startswith("gru") else "tcn")
        obs = _histories(recorded["proprio"], student.run.network.history_len)
        want = np.asarray(student.apply(student.params, jnp.asarray(obs))[0])
    got = policy.act(obs, None)
    assert np.abs(want).max() > 0.3
    np.testing.assert_allclose(got, want, atol=1e-5, rtol=0)
    contract = read_contract(out)
    assert contract == json.loads(out.with_name(out.name + ".contract.json").read_text())
    assert contract["joints"][0] == "FR_hip_joint" and len(contract["default_pose_rad"]) == 12
    assert contract["control_dt_s"] == 0.02 and contract["action"]["scale"] == 0.25
    if kind != "teacher":
        assert contract["history"]["frames"] == 50 and contract["inputs"] == "proprio_history"


def test_the_exported_students_history_follows_its_contract(recorded, student_onnx) -> None:
    """Fed step by step as the suite feeds it (`first` at the start), the exported student keeps the same history
    a robot loop would build from the contract, and so gives the JAX student's actions."""
    student = load_student(CHECKPOINTS / "student")
    policy = ExportedPolicy(student_onnx, OURS)
    windows = _histories(recorded["proprio"], 50).reshape(len(recorded["proprio"]), -1, 50, 45)
    for t in range(len(recorded["proprio"])):
        obs = {"proprio": recorded["proprio"][t], "privileged": recorded["privileged"][t]}
        got = policy(obs, np.full(obs["proprio"].shape[0], t == 0))
        want = np.asarray(student.apply(student.params, jnp.asarray(windows[t]))[0])
        np.testing.assert_allclose(got, want, atol=1e-5, rtol=0)


def test_a_student_with_auxiliary_targets_acts_on_its_latent_and_exports_without_them(recorded, tmp_path) -> None:
    """The shipped student given auxiliary outputs (random extra columns of the encoder's last layer): saved, loaded
    and exported, it gives the shipped student's actions (to 1e-5), so the head reads the latent alone."""
    shipped = load_student(CHECKPOINTS / "student")
    network = dataclasses.replace(shipped.run.network, aux_targets=("base_lin_vel", "foot_contact"))
    run = dataclasses.replace(shipped.run, network=network)
    weights = jax.tree.map(np.asarray, shipped.params.network)
    last = weights["params"]["encoder"]["Dense_1"]
    extra = np.random.default_rng(0).normal(size=(last["kernel"].shape[0], 7)).astype(np.float32)
    last["kernel"] = np.concatenate([last["kernel"], extra], axis=1)
    last["bias"] = np.concatenate([last["bias"], np.ones(7, np.float32)])
    path = student_ckpt.save(tmp_path / "aux", run, shipped.teacher_run, shipped.params.replace(network=weights), {})
    aux = load_student(path)
    obs = jnp.asarray(_histories(recorded["proprio"][:20], 50))
    want, z = (np.asarray(x) for x in shipped.apply(shipped.params, obs))
    got, z_aux = (np.asarray(x) for x in aux.apply(aux.params, obs))
    np.testing.assert_allclose(got, want, atol=1e-5, rtol=0)  # (a wider last layer: another matmul's rounding)
    np.testing.assert_allclose(z_aux[:, : z.shape[1]], z, atol=1e-5, rtol=0)
    assert z_aux.shape[1] == z.shape[1] + 7
    exported = ExportedPolicy(export(path, tmp_path / "aux.onnx"), OURS)
    np.testing.assert_allclose(exported.act(np.asarray(obs), None), want, atol=1e-5, rtol=0)


def test_eval_scores_exported_files_and_names_what_is_wrong_with_a_bad_one(student_onnx, tmp_path) -> None:
    onnx_file = student_onnx
    npz_file = export(CHECKPOINTS / "teacher", tmp_path / "teacher.npz")
    out = train_main("eval", "--policy", str(onnx_file), str(npz_file), "--terrains", "flat", "--levels", "0",
                     "--seeds", "1", "--workers", "1", "--out-dir", str(tmp_path / "eval"))  # fmt: skip
    assert out.returncode == 0, out.stderr[-2000:]
    assert "student.onnx" in out.stdout and "teacher.npz" in out.stdout
    bad = {
        "not ONNX": (tmp_path / "junk.onnx", b"not a model"),
        "no contract": (tmp_path / "bare.npz", None),
    }
    np.savez(bad["no contract"][0], obs_mean=np.zeros(3))
    bad["not ONNX"][0].write_bytes(bad["not ONNX"][1])
    wrong = tmp_path / "wrong.onnx"
    wrong.write_bytes(onnx_file.read_bytes())  # a student's model with a teacher's contract beside it
    contract = json.loads((tmp_path / "teacher.npz.contract.json").read_text())
    (tmp_path / "wrong.onnx.contract.json").write_text(json.dumps(contract))
    import onnx

    model = onnx.load(str(wrong))
    del model.metadata_props[:]
    onnx.save(model, str(wrong))
    for what, path in (("not a readable", bad["not ONNX"][0]), ("no deploy contract", bad["no contract"][0]),
                       ("does not match its contract", wrong)):  # fmt: skip
        out = train_main("eval", "--policy", str(path))
        assert out.returncode == 1 and what in out.stderr and "Traceback" not in out.stderr, out.stderr
        assert out.stderr.count("\n") <= 1
