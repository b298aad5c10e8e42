"""Physics settings are chosen by test: MJX settles the robot where converged C MuJoCo does, and MJX and the CPU
twin follow the same trajectory under the same actions for the first 0.2 s."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from mujoco import mjx

import envs
from envs import observations, randomize, settling, terrain
from envs.twin import MujocoTwin
from tests.helpers import NUM_ENVS, smoke_config

pytestmark = pytest.mark.slow


def test_mjx_settles_where_c_mujoco_settles() -> None:
    """Dropped gently (2 cm) on every terrain type and hard (0.3 m) on all but the stairs, in one MJX call (one
    compile), the robot comes to rest where converged C MuJoCo does."""
    cfg = envs.rough()
    gentle, hard = settling.CASES, settling.HARD_CASES
    drops = (settling.DROP_HEIGHT,) * len(gentle) + (settling.HARD_DROP_HEIGHT,) * len(hard)
    tol_z = (0.01,) * len(gentle) + (0.002,) * len(hard)
    out = settling.mjx_drops(cfg, gentle + hard, drop_height=drops)
    assert np.all(np.isfinite(out["qpos"]))
    assert np.all(out["zmax"] <= out["z0"] + 0.01), "the robot bounced above its drop height"
    for i, case in enumerate(gentle + hard):
        ref = settling.reference(cfg, case, drop_height=drops[i])
        q = ref["qpos"]
        name = f"{case.terrain.name} dropped from {drops[i]} m"
        assert 1 - 2 * (q[4] ** 2 + q[5] ** 2) > 0.85, f"{name}: reference robot is not upright; pick another case"
        assert abs(out["qpos"][i, 2] - q[2]) < tol_z[i], name
        assert np.linalg.norm(out["qpos"][i, :2] - q[:2]) < 0.02, name


@pytest.mark.parametrize("latency_ms", [0, 10])
def test_mjx_and_cpu_twin_agree_for_the_first_200ms(latency_ms: int) -> None:
    """Same terrain, randomization, initial state and actions; MJX (float32) vs C MuJoCo (float64), without and
    with latency (MJX's per-episode delay, here fixed at 10 ms, against the twin's).

    The base agrees closely; a joint can diverge by a few centiradians where a foot's contact starts a step
    earlier in one simulator (their height-field colliders differ: MJX's own vs libccd), so joints are held to
    a median and a bound. The observed joint angles agree likewise: with latency both show the state `delay`
    before the step's end; the delayed case observes its delay (privileged slice `latency`), in both. Two seeds x
    four terrain types."""
    base = smoke_config()
    latency = (latency_ms / 1e3, latency_ms / 1e3)
    cfg = dataclasses.replace(
        base,
        randomization=dataclasses.replace(
            base.randomization, push_force=0.0, latency_s=latency, observe_latency=latency_ms > 0
        ),
        noise=dataclasses.replace(base.noise, level=0.0),
    )
    env = envs.Go1Env(cfg)
    types = jnp.array([1, 3, 4, 6], jnp.int32)  # rough, rough slope, stairs up, obstacles
    reset_to = jax.jit(jax.vmap(env.reset_to))
    step = jax.jit(jax.vmap(env.step))
    actions = 0.5 * np.asarray(jax.random.normal(jax.random.PRNGKey(6), (10, NUM_ENVS, env.action_size)))
    twin = MujocoTwin(cfg, NUM_ENVS, latency_s=latency_ms / 1e3)
    joints = observations.slice_of(cfg, "proprio", "joint_pos")
    errs, seen_errs, yaw_rate_err = [], [], []
    for seed in (5, 7):
        state = reset_to(jax.random.split(jax.random.PRNGKey(seed), NUM_ENVS), types, jnp.full(NUM_ENVS, 3, jnp.int32))
        heights = np.asarray(env.terrain_heights(state))
        dr = [jax.tree.map(lambda x, b=b: np.asarray(x)[b], state.info["dr"]) for b in range(NUM_ENVS)]
        cmd = jax.device_get(state.info["command"])
        heading = np.where(cmd.heading_mode, cmd.heading, np.nan)  # most envs hold a heading (heading_prob 0.8)
        reset_args = (heights, dr, np.asarray(state.data.qpos, np.float64), np.asarray(cmd.value))
        obs = twin.reset(*reset_args, heading=heading)
        np.testing.assert_allclose(obs["privileged"], np.asarray(state.obs["privileged"]), atol=1e-5)
        if latency_ms:
            np.testing.assert_allclose(obs["privileged"][:, -1], latency_ms / 1e3, rtol=1e-6)
        s = state
        mjx_qpos, c_qpos, seen = [], [], []
        for k in range(10):
            s = step(s, jnp.asarray(actions[k]))
            mjx_qpos.append(np.asarray(s.data.qpos))
            obs, _ = twin.step(actions[k])
            c_qpos.append(twin.qpos)
            seen.append(np.abs(obs["proprio"][:, joints] - np.asarray(s.obs["proprio"])[:, joints]))
            # Both steer the yaw-rate command from the pose after the step, the one the policy observes.
            yaw_rate_err.append(np.abs(twin.command[:, 2] - np.asarray(s.info["command"].value[:, 2])))
        assert not np.any(np.asarray(s.done)), "an episode ended during the comparison"
        np.testing.assert_allclose(obs["privileged"][:, :3], np.asarray(s.obs["privileged"])[:, :3], atol=0.02)
        errs.append(np.abs(np.stack(mjx_qpos) - np.stack(c_qpos)))  # [10 steps, envs, nq]
        seen_errs.append(np.stack(seen))  # [10 steps, envs, 12]
    err = np.concatenate(errs, axis=1)
    assert err[:, :, :3].max() < 1e-2, err[:, :, :3].max(axis=(0, 2))  # base position [m] over 0.2 s
    assert err[:, :, 3:7].max() < 1e-2, err[:, :, 3:7].max(axis=(0, 2))  # orientation (quaternion)
    joints_01 = err[:5, :, 7:].max(axis=(0, 2))  # per env, first 0.1 s [rad]
    assert np.median(joints_01) < 5e-3, joints_01
    assert err[:, :, 7:].max() < 0.1, err[:, :, 7:].max(axis=(0, 2))
    seen_err = np.concatenate(seen_errs, axis=1)  # observed joint angles [rad]
    assert np.median(seen_err[:5].max(axis=(0, 2))) < 5e-3 and seen_err.max() < 0.1, seen_err.max(axis=(0, 2))
    # 0.5 x the yaw difference (0.006 measured here): the steering is in step and from the same pose.
    assert np.max(yaw_rate_err) < 0.02, np.max(yaw_rate_err, axis=0)


@pytest.mark.parametrize(
    "knee_condim, max_contact_points", [(3, 8), (3, 0), (1, 8)], ids=["default", "uncapped", "condim1-max8"]
)
def test_feet_carry_the_robots_weight_at_rest(knee_condim: int, max_contact_points: int) -> None:
    """The foot forces decoded from the constraint rows (an observation) add up to the robot's weight once it
    stands on flat ground, in MJX and in the C twin, also when the knees' contacts own one row (condim 1) and
    MJX keeps only the deepest contacts (max_contact_points: which contact fills a slot changes every step)."""
    base = smoke_config()
    p = dataclasses.replace(base.physics, knee_condim=knee_condim, max_contact_points=max_contact_points)
    cfg = dataclasses.replace(base, physics=p)
    env = envs.Go1Env(cfg)
    t = cfg.terrain
    weight = float(env.mj_model.body_mass.sum()) * 9.81
    flat = terrain.to_elevation(np.zeros((t.cells, t.cells), np.float32), t.max_height).ravel()
    m = env.mjx_model.replace(hfield_data=jnp.asarray(flat))
    d = env._data0.replace(qpos=jnp.asarray(env.home_qpos), ctrl=jnp.asarray(env.default_pose))
    d = jax.jit(lambda d: jax.lax.fori_loop(0, 300, lambda _, x: mjx.step(m, x), d))(d)  # 1.5 s
    mjx_forces = np.asarray(env.foot_forces(d))
    twin = MujocoTwin(cfg, 1)
    twin.reset(np.zeros((1, t.cells, t.cells)), [randomize.nominal()], env.home_qpos[None], np.zeros((1, 3)))
    for _ in range(75):  # 1.5 s of control steps
        _, info = twin.step(np.zeros((1, env.action_size)))
    for forces in (mjx_forces, info.foot_force[0]):
        assert np.all(forces > 0.1 * weight), forces  # every foot carries some of it
        assert abs(forces.sum() - weight) < 0.05 * weight, (forces, weight)


def test_mjx_skips_the_sensors_the_c_model_keeps(env: envs.Go1Env) -> None:
    """No observation reads sensordata, so MJX does not compute it; viewers and the twin's C model keep them."""
    assert env.mj_model.nsensor == 3
    assert not env.mj_model.opt.disableflags & mjx.DisableBit.SENSOR
    assert env.mjx_model.opt.disableflags & mjx.DisableBit.SENSOR
