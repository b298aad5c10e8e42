"""Checks run in a subprocess with 4 virtual CPU devices (XLA's device count is fixed when JAX starts):
`python -m tests.parallel.devices NAME` prints one JSON line. tests/parallel/test_sharding.py runs them."""

from __future__ import annotations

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
    """Two PPO updates of the toy task on 1 device and on 4 (same seed, same global batch of 64 envs), a third
    on 1 device from the 4-device state, and the device-count errors."""
    from common import sharding
    from common.errors import ConfigError
    from teacher.ppo import make_train
    from teacher.train import jitted
    from tests.teacher.test_train import toy_run

    run = toy_run()
    init, update = make_train(ToyEnv(), run)
    out = {}
    for devices in (1, 4):
        init_jit, update_jit, place = jitted(init, update, run.num_envs, devices)
        ts, es = init_jit(jax.random.PRNGKey(3))
        for i in range(2):
            ts, es, metrics = update_jit(ts, es, jax.random.PRNGKey(10 + i))
        leaf = es.info["target"]
        out[devices] = (jax.device_get(ts.params), jax.device_get(es.obs), float(metrics["loss/policy"]))
        out[f"shards_{devices}"] = len({s.device for s in leaf.addressable_shards if s.data.shape[0] < run.num_envs})
        # a 4-device state resumed on 1 device: placed there and updated, it matches the 1-device run's next update
        if devices == 4:
            host = jax.device_get((ts, es))
            _, update_1, place_1 = jitted(init, update, run.num_envs, 1)
            resumed = update_1(*place_1(*host), jax.random.PRNGKey(12))[0]
    _, update_1, _ = jitted(init, update, run.num_envs, 1)
    ts1, es1 = jitted(init, update, run.num_envs, 1)[0](jax.random.PRNGKey(3))
    for i in range(3):
        ts1, es1, _ = update_1(ts1, es1, jax.random.PRNGKey(10 + i))
    params_diff, params_scale = _max_diff(out[1][0], out[4][0])
    obs_diff, _ = _max_diff(out[1][1], out[4][1])
    resumed_diff, _ = _max_diff(jax.device_get(ts1.params), jax.device_get(resumed.params))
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
        "shards": out["shards_4"],
        "loss": [out[1][2], out[4][2]],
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
    out = {}
    for devices in (1, 4):
        mesh = sharding.make_mesh(devices) if devices > 1 else None
        fns = make_dagger(env, teacher, run, lambda tree, n, mesh=mesh: sharding.constrain(mesh, tree, n))
        progs = make_programs(fns, run, env, trun.network.latent_size, devices)
        fs, rs = progs.init(jax.random.PRNGKey(5))
        data, hold = progs.new_buffers()
        rs, segments, _ = progs.collect(fs.params, rs, jax.random.PRNGKey(6), np.float32(0.5))
        train, held = progs.split(segments)
        data = progs.add(data, train, jax.random.PRNGKey(7))
        fs, metrics = progs.fit(fs, data, jax.random.PRNGKey(8))
        out[devices] = jax.device_get((fs.params, rs.history, data.data.frames, float(metrics["loss/train"])))
        if devices == 4:
            out["shards"] = len(data.data.frames.addressable_shards)
            out["split"] = data.data.frames.addressable_shards[0].data.shape[0] < data.data.frames.shape[0]
            one = make_programs(make_dagger(env, teacher, run), run, env, trun.network.latent_size, 1)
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
        "shards": out["shards"],
        "split": out["split"],
        "loss": [out[1][3], out[4][3]],
    }


if __name__ == "__main__":
    print(json.dumps({"teacher": teacher, "student": student}[sys.argv[1]]()))
