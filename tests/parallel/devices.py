"""Checks run in a subprocess with 4 virtual CPU devices (XLA's device count is fixed when JAX starts):
`python -m tests.parallel.devices NAME` prints one JSON line. tests/parallel/test_sharding.py runs them."""

from __future__ import annotations

import dataclasses
import json
import sys

import jax
import numpy as np

from tests.toy import ToyEnv


def _max_diff(a, b) -> tuple[float, float]:
    """Largest absolute difference and largest magnitude over the leaves of two pytrees."""
    pairs = list(zip(jax.tree.leaves(a), jax.tree.leaves(b)))
    diff = max(float(np.max(np.abs(np.asarray(x) - np.asarray(y)))) for x, y in pairs)
    scale = max(float(np.max(np.abs(np.asarray(x)))) for x, _ in pairs)
    return diff, scale


def teacher() -> dict:
    """Two PPO updates of the toy task on 1 device and on 4 (same seed, same global batch of 64 envs); the 4-device
    state written to a resume file, read back and updated on 1 device against the 1-device run's third update;
    the device-count errors."""
    import pathlib
    import tempfile

    from common import checkpoint as io
    from common import sharding
    from common.errors import ConfigError
    from teacher.ppo import make_train
    from teacher.train import jitted
    from tests.teacher.test_train import toy_run

    run = toy_run()
    init, update = make_train(ToyEnv(), run)
    programs = {devices: jitted(init, update, run.num_envs, devices) for devices in (1, 4)}
    out = {}
    for devices, (init_jit, update_jit, _) in programs.items():
        ts, es = init_jit(jax.random.PRNGKey(3))
        for i in range(2):
            ts, es, metrics = update_jit(ts, es, jax.random.PRNGKey(10 + i))
        out[devices] = (jax.device_get(ts.params), jax.device_get(es.obs), (ts, es))
    target = es.info["target"]
    shards = len({s.device for s in target.addressable_shards if s.data.shape[0] < run.num_envs})
    _, update_1, place_1 = programs[1]
    third = update_1(*out[1][2], jax.random.PRNGKey(12))[0]
    with tempfile.TemporaryDirectory() as d:  # what a checkpoint's resume.msgpack holds, read on 1 device
        path = pathlib.Path(d) / "resume.msgpack"
        io.atomic_write(path, io.to_msgpack({"ts": out[4][2][0], "es": out[4][2][1]}))
        template = jax.eval_shape(init, jax.random.PRNGKey(0))
        saved = io.read_msgpack(path, {"ts": template[0], "es": template[1]}, "test")
    resumed = update_1(*place_1(saved["ts"], saved["es"]), jax.random.PRNGKey(12))[0]
    params_diff, params_scale = _max_diff(out[1][0], out[4][0])
    obs_diff, _ = _max_diff(out[1][1], out[4][1])
    resumed_diff, _ = _max_diff(jax.device_get(third.params), jax.device_get(resumed.params))
    errors = []
    for devices, num_envs in ((3, 64), (5, 64), (0, 64)):
        try:
            errors.append(str(sharding.device_count(devices, num_envs)))
        except ConfigError as e:
            errors.append(str(e))
    return {
        "errors": errors,
        "params_diff": params_diff,
        "params_scale": params_scale,
        "obs_diff": obs_diff,
        "resumed_diff": resumed_diff,
        "shards": shards,
    }


def student() -> dict:
    """One DAgger iteration (collect, aggregate, fit) on the toy task from a random teacher, on 1 device and on 4
    (same seed, 64 envs); the 4-device state resumed on 1 device; the buffer's segments split over 4 devices."""
    from common import sharding
    from student.config import StudentRun, smoke
    from student.dagger import make_dagger
    from student.train import make_programs
    from teacher import checkpoint as teacher_ckpt
    from teacher import networks as teacher_nets
    from tests.teacher.test_train import toy_run

    env = ToyEnv()
    trun = toy_run()
    net = teacher_nets.make_network(trun.network, env.proprio_size, env.action_size)
    tparams = teacher_nets.init_params(net, jax.random.PRNGKey(0), env.obs_sizes["privileged"])
    infer = teacher_ckpt.make_inference(net)
    teacher = teacher_ckpt.Teacher(
        trun, {}, tparams, lambda o: infer(tparams, o)[0], lambda o: infer(tparams, o)[1], infer
    )
    run = smoke(StudentRun())
    run = StudentRun(num_envs=64, dagger=run.dagger, network=run.network)
    prioritized = dataclasses.replace(run, dagger=dataclasses.replace(run.dagger, priority=0.6))
    out, programs = {}, {}
    for devices in (1, 4):
        mesh = sharding.make_mesh(devices) if devices > 1 else None
        constrain = lambda tree, n, mesh=mesh: sharding.constrain(mesh, tree, n)  # noqa: E731
        fns = make_dagger(env, teacher, run, constrain)
        programs[devices] = progs = make_programs(fns, run, env, mesh)
        fs, rs = progs.init(jax.random.PRNGKey(5))
        data, hold = progs.new_buffers()
        rs, segments, _ = progs.collect(fs.params, rs, jax.random.PRNGKey(6), np.float32(0.5))
        train, held = progs.split(segments)
        data = progs.add(data, train, jax.random.PRNGKey(7))
        # the same fit drawing its frames by the students' disagreement (dagger.priority)
        by_priority = make_programs(make_dagger(env, teacher, prioritized, constrain), prioritized, env, mesh)
        out[f"prioritized_{devices}"] = jax.device_get(by_priority.fit(fs, data, jax.random.PRNGKey(8))[0].params)
        fs, metrics = progs.fit(fs, data, jax.random.PRNGKey(8))
        out[devices] = jax.device_get((fs.params, rs.history, data.data.frames, float(metrics["loss/train"])))
        if devices == 4:
            out["shards"] = len(data.data.frames.addressable_shards)
            out["split"] = data.data.frames.addressable_shards[0].data.shape[0] < data.data.frames.shape[0]
            one = programs[1]
            fs1, rs1, data1, _ = one.place(*jax.device_get((fs, rs, data, hold)))
            resumed = one.fit(fs1, data1, jax.random.PRNGKey(9))[0]
            again = progs.fit(fs, data, jax.random.PRNGKey(9))[0]
            out["resumed_diff"] = _max_diff(jax.device_get(resumed.params), jax.device_get(again.params))[0]
    params_diff, params_scale = _max_diff(out[1][0], out[4][0])
    return {
        "params_diff": params_diff,
        "params_scale": params_scale,
        "history_diff": _max_diff(out[1][1], out[4][1])[0],
        "frames_diff": _max_diff(out[1][2], out[4][2])[0],
        "resumed_diff": out["resumed_diff"],
        "prioritized_diff": _max_diff(out["prioritized_1"], out["prioritized_4"])[0],
        "prioritized_moved": _max_diff(out["prioritized_1"], out[1][0])[0],
        "shards": out["shards"],
        "split": out["split"],
        "loss": [out[1][3], out[4][3]],
    }


if __name__ == "__main__":
    print(json.dumps({name: {"teacher": teacher, "student": student}[name]() for name in sys.argv[1:]}))
