"""The env contract: observation layout (and docs/observations.md's table of it, docs/rewards.md's terms),
determinism, NaN-free random rollouts on every terrain type, randomization visible to the teacher, terminal
observations kept, reward terms logged."""

from __future__ import annotations

import pathlib
import re

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs
from common.errors import ConfigError
from envs import observations, randomize, rewards
from tests.helpers import NUM_ENVS, all_types, smoke_config

DOCS = pathlib.Path(__file__).parents[2] / "docs"


def docs_table() -> dict[str, list[tuple[str, int]]]:
    """Rows `| key | slice | size | ...` of docs/observations.md's table."""
    rows: dict[str, list[tuple[str, int]]] = {"proprio": [], "privileged": []}
    for line in (DOCS / "observations.md").read_text().splitlines():
        m = re.match(r"^\|\s*`?(proprio|privileged)`?\s*\|\s*`([a-z_]+)`\s*\|\s*(\d+)\s*\|", line)
        if m:
            rows[m.group(1)].append((m.group(2), int(m.group(3))))
    return rows


def test_documented_observation_table_matches_layout() -> None:
    layout = observations.layout(envs.rough())
    table = docs_table()
    assert table["proprio"] == list(layout["proprio"])
    # The table lists the privileged slices that follow the (repeated) proprio ones.
    n = len(layout["proprio"])
    assert table["privileged"] == list(layout["privileged"][n:])


def test_documented_reward_table_matches_the_terms_and_scales() -> None:
    rows = re.findall(r"^\|\s*`([a-z_]+)`\s*\|\s*([-0-9.e]+)\s*\|", (DOCS / "rewards.md").read_text(), re.M)
    scales = rewards.RewardConfig().scales
    assert [name for name, _ in rows] == list(rewards.REWARD_TERMS)
    assert {name: float(s) for name, s in rows} == {name: scales.get(name, 0.0) for name in rewards.REWARD_TERMS}


def test_obs_shapes_match_layout(env: envs.Go1Env, rollout: dict) -> None:
    sizes = observations.sizes(env.cfg)
    for state in (rollout["first"], rollout["states"][-1]):
        assert set(state.obs) == {"proprio", "privileged"}
        for k, n in sizes.items():
            assert state.obs[k].shape == (NUM_ENVS, n)
            assert state.info["terminal_obs"][k].shape == (NUM_ENVS, n)
    assert env.observation_size == {k: (n,) for k, n in sizes.items()}


def test_random_rollout_is_finite_on_every_type(env: envs.Go1Env, batched: dict, keys: jax.Array) -> None:
    seen = set()
    for level in (2, 9):
        for offset in range(2):
            types = (all_types(level)[0] + offset) % len(envs.TERRAIN_NAMES)
            seen |= set(np.asarray(types).tolist())
            state = batched["reset_to"](keys, types, jnp.full(NUM_ENVS, level, jnp.int32))
            for i in range(30):
                a = jax.random.uniform(jax.random.PRNGKey(i), (NUM_ENVS, env.action_size), minval=-2, maxval=2)
                state = batched["step"](state, a)
                for leaf in jax.tree.leaves((state.obs, state.reward, state.data.qpos)):
                    assert np.all(np.isfinite(np.asarray(leaf)))
    assert seen == set(range(len(envs.TERRAIN_NAMES)))


def test_a_blown_up_state_falls_and_logs_finite_metrics(env: envs.Go1Env, batched: dict, rollout: dict) -> None:
    """Non-finite physics (one env's velocities NaN) ends that episode as a fall with zero reward, and every
    logged metric stays finite: a NaN there would stop the teacher's training (teacher/train.py checks them)."""
    state = jax.device_put(rollout["states"][3])
    state = state.replace(data=state.data.replace(qvel=state.data.qvel.at[0].set(jnp.nan)))
    out = jax.device_get(batched["step"](state, jnp.zeros((NUM_ENVS, env.action_size))))
    assert out.done[0] == 1.0 and out.metrics["episode/fell"][0] == 1.0 and out.reward[0] == 0.0
    for name, value in out.metrics.items():
        assert np.all(np.isfinite(value)), name
    for leaf in jax.tree.leaves(out.obs):
        assert np.all(np.isfinite(leaf))


def test_same_key_same_rollout(env: envs.Go1Env, batched: dict, keys: jax.Array, rollout: dict) -> None:
    state = batched["reset"](keys)
    key = jax.random.PRNGKey(1)
    for i in range(5):
        action = jax.random.uniform(jax.random.fold_in(key, i), (NUM_ENVS, env.action_size), minval=-1, maxval=1)
        state = batched["step"](state, action)
    ref = rollout["states"][5]
    for a, b in zip(jax.tree.leaves(state.obs), jax.tree.leaves(ref.obs)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    other = batched["reset"](jax.random.split(jax.random.PRNGKey(99), NUM_ENVS))
    assert not np.allclose(np.asarray(other.obs["privileged"]), np.asarray(rollout["first"].obs["privileged"]))


def test_randomization_changes_per_episode_and_is_observed(env: envs.Go1Env, rollout: dict) -> None:
    cfg = env.cfg
    states = rollout["states"]
    dones = np.stack([np.asarray(s.done) for s in states[1:]])  # [T, B]
    env_i, t = next((b, int(np.argmax(dones[:, b]))) for b in range(NUM_ENVS) if dones[:, b].any())
    before, after = states[t], states[t + 1]  # the episode ended on step t + 1
    dr_before = jax.tree.map(lambda x: np.asarray(x)[env_i], before.info["dr"])
    dr_after = jax.tree.map(lambda x: np.asarray(x)[env_i], after.info["dr"])
    assert dr_before.friction != dr_after.friction
    assert not np.allclose(dr_before.joint_offset, dr_after.joint_offset)
    for state, dr in ((before, dr_before), (after, dr_after)):
        priv = np.asarray(state.obs["privileged"])[env_i]
        for name, value in randomize.privileged_parts(dr).items():
            np.testing.assert_allclose(priv[observations.slice_of(cfg, "privileged", name)], np.ravel(value), rtol=1e-6)


def test_terminal_obs_kept_on_truncation(env: envs.Go1Env, rollout: dict) -> None:
    """Episodes of the smoke config last 2 s = 100 steps; at a time-out the terminal obs is the old episode's."""
    truncated_any = False
    for prev, state in zip(rollout["states"][:-1], rollout["states"][1:]):
        trunc = np.asarray(state.info["truncation"]) > 0
        for b in np.flatnonzero(trunc):
            truncated_any = True
            assert state.done[b] == 1.0
            term = np.asarray(state.info["terminal_obs"]["privileged"])[b]
            first = np.asarray(state.obs["privileged"])[b]
            # the terminal obs continues the old episode: same randomization as before the reset ...
            s = observations.slice_of(env.cfg, "privileged", "joint_offset")
            np.testing.assert_allclose(term[s], np.asarray(prev.obs["privileged"])[b][s])
            # ... and the returned obs starts the new one
            assert not np.allclose(term[s], first[s])
        not_done = np.asarray(state.done) == 0
        np.testing.assert_array_equal(
            np.asarray(state.info["terminal_obs"]["privileged"])[not_done],
            np.asarray(state.obs["privileged"])[not_done],
        )
    assert truncated_any, "no episode reached its time limit in the rollout"


def test_every_active_reward_term_is_logged(env: envs.Go1Env, rollout: dict) -> None:
    state = rollout["states"][-1]
    logged = {k.removeprefix("reward/") for k in state.metrics if k.startswith("reward/")}
    assert logged == {k for k, v in env.cfg.rewards.scales.items() if v != 0}
    assert logged <= set(rewards.REWARD_TERMS)


def test_swing_peak_is_each_swings_highest_foot_clearance(env: envs.Go1Env, rollout: dict) -> None:
    peaks = np.stack([np.asarray(st.info["swing_peak"]) for st in rollout["states"]])  # [steps, envs, 4]
    contact = np.stack([np.asarray(st.info["last_contact"]) for st in rollout["states"]])
    assert np.all(np.isfinite(peaks)) and np.all(peaks >= 0.0) and np.all(peaks < 1.0)
    np.testing.assert_array_equal(peaks[contact], 0.0)  # a foot on the ground starts its next swing from 0
    swinging = (
        ~contact[1:] & ~contact[:-1] & (np.stack([np.asarray(st.done) for st in rollout["states"][1:]]) == 0)[..., None]
    )
    assert np.all(peaks[1:][swinging] >= peaks[:-1][swinging])  # within a swing the peak never comes down
    assert peaks.max() > 0.01  # random actions lift feet


def test_feet_swing_height_penalizes_touchdowns_below_and_above_the_target() -> None:
    import dataclasses

    z3, z4, z12 = jnp.zeros(3), jnp.zeros(4), jnp.zeros(12)
    q = rewards.StepQuantities(
        command=jnp.array([0.5, 0.0, 0.0]), lin_vel=z3, ang_vel=z3, gravity=jnp.array([0.0, 0.0, -1.0]),
        joint_pos=z12, joint_vel=z12, joint_acc=z12, torques=z12, action=z12, last_action=z12,
        air_time_on_touchdown=z4, touchdown=jnp.array([1.0, 1.0, 0.0, 0.0]),
        swing_peak_on_touchdown=jnp.array([0.05, 0.15, 0.0, 0.0]), shank_collisions=jnp.float32(0.0),
        joint_limit_excess=z12, fell=jnp.float32(0.0),
    )  # fmt: skip
    cfg = dataclasses.replace(envs.rough().rewards, swing_height_target=0.1)
    np.testing.assert_allclose(rewards.feet_swing_height(q, cfg), 0.25 + 0.25, rtol=1e-6)  # (0.5 - 1)^2 + (1.5 - 1)^2
    standing = q.replace(command=z3)
    assert float(rewards.feet_swing_height(standing, cfg)) == 0.0


def test_a_reward_term_at_scale_zero_is_no_config_difference() -> None:
    import dataclasses

    from common import configio

    cfg = envs.rough()
    scales = {k: v for k, v in cfg.rewards.scales.items() if v != 0}
    without = dataclasses.replace(cfg, rewards=dataclasses.replace(cfg.rewards, scales=scales))
    assert configio.differences(cfg, without) == []
    other = dataclasses.replace(cfg, rewards=dataclasses.replace(cfg.rewards, scales={**scales, "torques": -1.0}))
    assert configio.differences(cfg, other) == ["rewards.scales"]


def test_actions_move_the_robot_and_pushes_happen(env: envs.Go1Env, rollout: dict) -> None:
    s = observations.slice_of(env.cfg, "privileged", "push_force")
    pushes = [np.abs(np.asarray(st.obs["privileged"])[:, s]).max() for st in rollout["states"]]
    assert max(pushes) > 1.0  # the smoke config pushes every 0.5-1 s
    qpos = np.stack([np.asarray(st.data.qpos)[:, 7:] for st in rollout["states"][1:20]])
    assert qpos.std(axis=0).max() > 0.01


@pytest.mark.parametrize("bad", [{"ctrl_dt": 0.013}, {"episode_s": 0.0}, {"action_scale": -1.0}])
def test_invalid_config_names_the_field(bad: dict) -> None:
    import dataclasses

    with pytest.raises(ConfigError, match=next(iter(bad))):
        envs.validate(dataclasses.replace(envs.rough(), **bad))


@pytest.mark.parametrize(
    "section, field, value",
    [
        ("physics", "knee_condim", 2),
        ("physics", "max_contact_points", -1),
        ("terrain", "bank_size", -1),
        ("terrain", "proportions", (1.0, 1.0)),
        ("commands", "lin_vel_x", (1.0, -1.0)),
        ("commands", "heading_prob", 1.5),
        ("commands", "lateral_prob", -0.1),
        ("randomization", "friction", (0.0, 1.0)),
        ("randomization", "latency_s", (0.0, 0.007)),  # not whole 5 ms physics steps
        ("randomization", "latency_s", (0.0, 0.025)),  # more than one control step
        ("rewards", "tracking_sigma", 0.0),
        ("noise", "level", -1.0),
        ("curriculum", "promote_distance", 10.0),
    ],
)
def test_invalid_nested_field_names_the_field(section: str, field: str, value: object) -> None:
    import dataclasses

    cfg = envs.rough()
    bad = dataclasses.replace(cfg, **{section: dataclasses.replace(getattr(cfg, section), **{field: value})})
    with pytest.raises(ConfigError, match=f"{section}.{field}"):
        envs.validate(bad)


def test_only_positive_clips_the_other_terms_but_keeps_the_fall_penalty() -> None:
    import dataclasses

    import jax.numpy as jnp

    z3, z4, z12 = jnp.zeros(3), jnp.zeros(4), jnp.zeros(12)
    q = rewards.StepQuantities(
        command=z3, lin_vel=z3, ang_vel=z3, gravity=jnp.array([0.0, 0.0, -1.0]), joint_pos=z12, joint_vel=z12,
        joint_acc=z12, torques=jnp.full(12, 2.0), action=z12, last_action=z12, air_time_on_touchdown=z4,
        touchdown=z4, swing_peak_on_touchdown=z4, shank_collisions=jnp.float32(0.0), joint_limit_excess=z12,
        fell=jnp.float32(1.0),
    )  # fmt: skip
    cfg = dataclasses.replace(envs.rough().rewards, scales={"torques": -1.0, "termination": -200.0})
    total, terms = rewards.compute(q, cfg, dt=0.02)
    # torques: -48 * 0.02 = -0.96, clipped to 0; termination: -200 * 0.02 = -4, added after the clip
    np.testing.assert_allclose([terms["reward/torques"], terms["reward/termination"]], [-0.96, -4.0], rtol=1e-6)
    np.testing.assert_allclose(total, -4.0, rtol=1e-6)
    unclipped, _ = rewards.compute(q, dataclasses.replace(cfg, only_positive=False), dt=0.02)
    np.testing.assert_allclose(unclipped, -4.96, rtol=1e-6)


def test_unknown_reward_term_is_an_error() -> None:
    import dataclasses

    cfg = envs.rough()
    bad = dataclasses.replace(cfg, rewards=dataclasses.replace(cfg.rewards, scales={"trackin_lin_vel": 1.0}))
    with pytest.raises(ConfigError, match="trackin_lin_vel"):
        envs.validate(bad)


def test_latency_is_drawn_per_episode_over_its_whole_physics_steps() -> None:
    import dataclasses

    import jax

    cfg = smoke_config()
    delayed = dataclasses.replace(cfg, randomization=dataclasses.replace(cfg.randomization, latency_s=(0.0, 0.02)))
    state = jax.jit(jax.vmap(envs.Go1Env(delayed).reset))(jax.random.split(jax.random.PRNGKey(0), 64))
    assert set(np.asarray(state.info["delay"]).tolist()) == {0, 1, 2, 3, 4}  # 0..20 ms in 5 ms steps
    assert "delay" not in jax.eval_shape(envs.Go1Env(cfg).reset, jax.random.PRNGKey(0)).info  # no delay: no entry


def test_an_observed_latency_is_each_episodes_own_delay_and_changes_nothing_else() -> None:
    """randomization.observe_latency appends the episode's delay [s] to the privileged observation, from its
    first observation on, and an auto-reset's fresh episode observes its own new delay; the episodes themselves
    (delays, states, the rest of the observation) are unchanged."""
    import dataclasses

    cfg = smoke_config()
    delayed = dataclasses.replace(cfg, randomization=dataclasses.replace(cfg.randomization, latency_s=(0.0, 0.02)))
    seen = dataclasses.replace(delayed, randomization=dataclasses.replace(delayed.randomization, observe_latency=True))
    assert [n for n, _ in observations.layout(seen)["privileged"]] == [
        n for n, _ in observations.layout(delayed)["privileged"]
    ] + ["latency"]
    keys = jax.random.split(jax.random.PRNGKey(1), 16)
    ending = jnp.arange(16) % 2 == 0  # these envs are at their episode's last step: the step auto-resets them
    states = []
    for c in (delayed, seen):
        env = envs.Go1Env(c)
        state = jax.jit(jax.vmap(env.reset))(keys)
        last = state.replace(info={**state.info, "step": jnp.where(ending, c.episode_steps - 1, state.info["step"])})
        states.append((state, jax.jit(jax.vmap(env.step))(last, jnp.zeros((16, env.action_size)))))
    reset, stepped = states[1]
    assert np.asarray(stepped.done)[np.asarray(ending)].all() and not np.asarray(stepped.done)[1::2].any()
    assert (np.asarray(stepped.info["delay"]) != np.asarray(reset.info["delay"]))[np.asarray(ending)].any()
    for plain, observed in zip(*states):
        delay_s = np.asarray(observed.info["delay"]) * np.float32(cfg.physics.timestep)
        np.testing.assert_array_equal(np.asarray(plain.info["delay"]), np.asarray(observed.info["delay"]))
        np.testing.assert_allclose(np.asarray(observed.obs["privileged"])[:, -1], delay_s, rtol=1e-6)
        np.testing.assert_array_equal(
            np.asarray(observed.obs["privileged"])[:, :-1], np.asarray(plain.obs["privileged"])
        )
        np.testing.assert_array_equal(np.asarray(observed.data.qpos), np.asarray(plain.data.qpos))
    assert len(set(np.asarray(states[1][0].info["delay"]).tolist())) > 1
