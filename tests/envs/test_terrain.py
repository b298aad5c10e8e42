"""Terrain generator formulas and the height lookup."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

import envs
from envs import robot, terrain
from envs.terrain import TerrainConfig, TerrainType

CFG = TerrainConfig()


def make(t: TerrainType, level: int, seed: int = 0) -> np.ndarray:
    return np.asarray(terrain.generate(CFG, jax.random.PRNGKey(seed), jnp.int32(t), jnp.int32(level)))


def ring_profile(h: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Heights along +x from the centre (row through y = 0), with their x."""
    mid = CFG.cells // 2
    x = np.linspace(-CFG.half_extent, CFG.half_extent, CFG.cells)
    return x[mid:], h[mid, mid:]


@pytest.mark.parametrize("level", [0, 3, 6, 9])
def test_stair_riser_matches_formula(level: int) -> None:
    d = level / 9
    for t, sign in ((TerrainType.STAIRS_UP, 1.0), (TerrainType.STAIRS_DOWN, -1.0)):
        _, prof = ring_profile(make(t, level))
        jumps = np.diff(prof)
        jumps = jumps[np.abs(jumps) > 1e-6]
        np.testing.assert_allclose(jumps, sign * (0.05 + 0.18 * d), rtol=1e-5)


@pytest.mark.parametrize("level", [1, 5, 9])
def test_slope_gradient_matches_formula(level: int) -> None:
    x, prof = ring_profile(make(TerrainType.SLOPE, level))
    off = x > 0.5 * CFG.platform + 0.1
    grad = np.abs(np.diff(prof[off]) / np.diff(x[off]))
    np.testing.assert_allclose(grad, 0.4 * level / 9, rtol=1e-4)


@pytest.mark.parametrize("level", [0, 4, 9])
def test_obstacle_heights_match_formula(level: int) -> None:
    hmax = 0.05 + 0.2 * level / 9
    values = np.unique(make(TerrainType.OBSTACLES, level, seed=3))
    allowed = np.array([-1.0, -0.5, 0.0, 0.5, 1.0]) * hmax
    assert np.all(np.min(np.abs(values[:, None] - allowed[None]), axis=1) < 1e-6), values
    assert np.abs(values).max() == pytest.approx(hmax, rel=1e-5)


@pytest.mark.parametrize("level", [0, 5, 9])
def test_rough_amplitude_matches_formula(level: int) -> None:
    a = 0.01 + 0.09 * level / 9
    h = make(TerrainType.ROUGH, level, seed=1)
    assert h.max() - h.min() <= a + 1e-6
    assert h.max() - h.min() > 0.8 * a  # 41 x 41 uniform draws reach close to both ends


def test_platform_is_flat_and_level_zero_is_gentle() -> None:
    mid, half = CFG.cells // 2, int(0.5 * CFG.platform / CFG.cell) - 1  # strictly inside the platform
    for t in TerrainType:
        h = make(t, 9)
        assert np.all(h[mid - half : mid + half + 1, mid - half : mid + half + 1] == 0.0), t.name
    assert CFG.max_height >= max(np.abs(make(t, 9)).max() for t in TerrainType)


def test_height_at_matches_mujoco_ray_cast() -> None:
    """Our lookup is the surface MuJoCo collides with: compare against mj_ray on a random map."""
    rng = np.random.default_rng(0)
    n, half, hmax = 21, 1.0, 0.5
    heights = rng.uniform(-0.3, 0.3, (n, n)).astype(np.float32)
    spec = mujoco.MjSpec()
    spec.add_hfield(name="h", size=[half, half, 2 * hmax, 0.1], nrow=n, ncol=n, userdata=[0.5] * (n * n))
    spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_HFIELD, hfieldname="h", pos=[0, 0, -hmax])
    model = spec.compile()
    model.hfield_data[:] = terrain.to_elevation(heights, hmax).ravel()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    xy = rng.uniform(-0.95 * half, 0.95 * half, (200, 2))
    geomid = np.zeros(1, np.int32)
    ray = np.array(
        [
            5.0 - mujoco.mj_ray(model, data, np.array([x, y, 5.0]), np.array([0, 0, -1.0]), None, 1, -1, geomid)
            for x, y in xy
        ]
    )
    cell = 2 * half / (n - 1)
    ours = terrain.height_at(np, heights, xy[:, 0], xy[:, 1], half, cell)
    np.testing.assert_allclose(ours, ray, atol=1e-5)
    ours_jax = terrain.height_at(jnp, jnp.asarray(heights), jnp.asarray(xy[:, 0]), jnp.asarray(xy[:, 1]), half, cell)
    np.testing.assert_allclose(np.asarray(ours_jax), ours, atol=1e-5)


def test_height_at_is_exact_at_nodes_and_clamps_outside() -> None:
    heights = np.arange(12, dtype=np.float32).reshape(3, 4)  # rows = y, cols = x
    half, cell = 1.5, 1.0  # x in [-1.5, 1.5] (4 cols); the map is treated as 3 rows starting at y = -1.5
    xs, ys = np.array([-1.5, -0.5, 1.5]), np.array([-1.5, -0.5, 0.5])
    np.testing.assert_allclose(terrain.height_at(np, heights, xs, ys, half, cell), [0.0, 5.0, 11.0])
    assert terrain.height_at(np, heights, np.array(9.0), np.array(-9.0), half, cell) == 3.0


def test_type_of_env_follows_proportions() -> None:
    types = terrain.type_of_env(CFG, 1000)
    share = np.bincount(types, minlength=len(TerrainType)) / 1000
    np.testing.assert_allclose(share, np.asarray(CFG.proportions) / sum(CFG.proportions), atol=2e-3)


def test_model_has_the_terrain_grid() -> None:
    m = robot.build_model(robot.PhysicsConfig(), CFG.cells, CFG.half_extent, CFG.max_height)
    assert (m.hfield_nrow[0], m.hfield_ncol[0]) == (CFG.cells, CFG.cells)
    assert m.body_subtreemass[1] == pytest.approx(12.74, abs=0.01)


def test_resets_draw_their_maps_from_the_bank(env: envs.Go1Env, rollout: dict) -> None:
    """Every reset's map is one of the bank's maps for its (type, level), named by its row (the state carries
    no map); the bank's maps are the generator's, distinct within a (type, level); bank_size = 0 generates and
    carries the map instead."""
    t = env.cfg.terrain
    types = len(terrain.TERRAIN_NAMES)
    bank = np.asarray(env._bank).reshape(types, t.num_levels, t.bank_size, t.cells**2)
    first = rollout["first"]
    assert "hfield" not in first.info
    heights = np.asarray(env.terrain_heights(first))
    for e in range(heights.shape[0]):
        ttype, level = int(first.info["terrain_type"][e]), int(first.info["terrain_level"][e])
        assert int(first.info["map_row"][e]) // t.bank_size == ttype * t.num_levels + level
        elevation = terrain.to_elevation(heights[e], t.max_height).ravel()
        assert np.abs(bank[ttype, level] - elevation[None]).max(axis=1).min() < 1e-6
    key = jax.random.fold_in(jax.random.fold_in(jax.random.fold_in(jax.random.PRNGKey(t.bank_seed), 1), 7), 3)
    expected = terrain.to_elevation(terrain.generate(t, key, jnp.int32(1), jnp.int32(7)), t.max_height)
    np.testing.assert_allclose(bank[1, 7, 3], np.asarray(expected).ravel(), atol=1e-6)
    rough = bank[terrain.TerrainType.ROUGH, 5]
    assert len({m.tobytes() for m in rough}) == t.bank_size
    fresh = envs.Go1Env(dataclasses.replace(env.cfg, terrain=dataclasses.replace(t, bank_size=0)))
    k = jax.random.PRNGKey(5)
    np.testing.assert_array_equal(
        np.asarray(fresh._new_map(k, jnp.int32(1), jnp.int32(7))["hfield"]),
        np.asarray(terrain.to_elevation(terrain.generate(t, k, jnp.int32(1), jnp.int32(7)), t.max_height)).ravel(),
    )


def test_terrain_under_feet_is_the_ground_below_each_foot_from_c_mujocos_kinematics(
    env: envs.Go1Env, rollout: dict
) -> None:
    """Go1Env.state_target("terrain_under_feet") (an auxiliary target for students): the base's height above the
    terrain at each foot minus the nominal height, the feet placed from qpos alone (so also in a reset state, whose
    geom positions MJX has not computed yet), as C MuJoCo's forward kinematics places them."""
    from envs import observations

    target = jax.jit(lambda s: env.state_target("terrain_under_feet", s))
    d = mujoco.MjData(env.mj_model)
    t = env.cfg.terrain
    first = rollout["first"]
    n = first.done.shape[0]
    # the robots moved off the flat start platform onto their maps' terrain, and turned (yaw 0.7 rad)
    qpos = np.array(first.data.qpos)
    qpos[:, 0:2] += np.stack([np.linspace(0.6, 1.4, n), np.linspace(-1.2, 0.9, n)], axis=-1)
    qpos[:, 3:7] = [np.cos(0.35), 0.0, 0.0, np.sin(0.35)]
    moved = first.replace(data=first.data.replace(qpos=jnp.asarray(qpos)))
    spread = []
    for state in (first, rollout["states"][60], moved):
        got = np.asarray(target(state))
        spread.append(np.ptp(got))
        assert got.shape == (state.done.shape[0], 4)
        heights = np.asarray(env.terrain_heights(state))
        for b in range(got.shape[0]):
            d.qpos[:] = np.asarray(state.data.qpos[b])
            mujoco.mj_kinematics(env.mj_model, d)
            feet = d.geom_xpos[env.foot_geoms]
            ground = terrain.height_at(np, heights[b], feet[:, 0], feet[:, 1], t.half_extent, t.cell)
            want = np.clip(d.qpos[2] - ground - env.cfg.nominal_height, -1.0, 1.0)
            np.testing.assert_allclose(got[b], want, atol=2e-5)
    assert spread[-1] > 0.01, "the moved robots should stand over uneven ground"
    assert observations.STATE_TARGETS["terrain_under_feet"] == 4
    with pytest.raises(KeyError, match="no state target"):
        env.state_target("height_of_the_moon", rollout["first"])
