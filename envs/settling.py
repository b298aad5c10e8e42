"""Settling (drop) test: does MJX, with a given timestep and solver budget, settle the robot where C MuJoCo settles it?

Used by tests/envs/test_physics.py (the chosen settings must pass) and benchmarks/physics_settings.py (the
sweep that chose them). The reference is C MuJoCo in float64 with a fine timestep (1 ms) and a converged
solver (100 Newton iterations); the robot holds its default pose with the PD servos and is dropped from
`drop_height` above the highest terrain under its footprint.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from envs import robot
from envs import terrain as terrain_lib
from envs.config import EnvConfig
from envs.go1_env import mjx

FOOTPRINT = np.stack(
    np.meshgrid(np.linspace(-0.3, 0.3, 7), np.linspace(-0.18, 0.18, 5), indexing="ij"), axis=-1
).reshape(-1, 2)


@dataclass(frozen=True)
class DropCase:
    """One drop: terrain type and level, map seed, base position (x, y) [m] and yaw [rad]."""

    terrain: terrain_lib.TerrainType
    level: int
    seed: int
    x: float
    y: float
    yaw: float


T = terrain_lib.TerrainType
# Where a passive robot (servos holding the home pose) comes to rest upright in the reference simulation, per
# terrain type; found by benchmarks/physics_settings.py --search. Stairs are low: on higher ones a passive
# robot straddling two treads tips over, which tests chaos, not settling.
CASES = (
    DropCase(T.FLAT, 0, 7, 1.0, 0.5, 0.0),
    DropCase(T.ROUGH, 8, 7, 1.0, 0.5, 0.0),
    DropCase(T.SLOPE, 2, 7, 1.0, 0.5, 0.0),
    DropCase(T.ROUGH_SLOPE, 2, 7, 1.0, 0.5, 1.5708),
    DropCase(T.STAIRS_UP, 0, 7, 1.15, 0.5, 0.0),
    DropCase(T.STAIRS_DOWN, 2, 7, 1.0, 0.5, 0.0),
    DropCase(T.OBSTACLES, 8, 7, 1.0, 0.5, 0.0),
)
DROP_HEIGHT = 0.02  # [m]
SECONDS = 1.5
# A hard drop (0.3 m, landing at 2.4 m/s) where the passive robot still lands on its feet; on stairs it tumbles.
HARD_DROP_HEIGHT = 0.3  # [m]
HARD_CASES = tuple(c for c in CASES if c.terrain not in (T.STAIRS_UP, T.STAIRS_DOWN))


def heights_for(cfg: EnvConfig, case: DropCase) -> np.ndarray:
    """The case's height map [m]."""
    return np.asarray(
        terrain_lib.generate(cfg.terrain, jax.random.PRNGKey(case.seed), jnp.int32(case.terrain), jnp.int32(case.level))
    )


def initial_qpos(
    model: mujoco.MjModel, cfg: EnvConfig, heights: np.ndarray, case: DropCase, drop_height: float
) -> np.ndarray:
    """Home pose above the highest terrain point under the footprint, pitched to the ground's front-rear slope."""
    c, s = np.cos(case.yaw), np.sin(case.yaw)
    px = case.x + c * FOOTPRINT[:, 0] - s * FOOTPRINT[:, 1]
    py = case.y + s * FOOTPRINT[:, 0] + c * FOOTPRINT[:, 1]
    h = terrain_lib.height_at(np, heights, px, py, cfg.terrain.half_extent, cfg.terrain.cell)
    front, rear = h[FOOTPRINT[:, 0] > 0.15].max(), h[FOOTPRINT[:, 0] < -0.15].max()
    pitch = np.arctan2(rear - front, FOOTPRINT[:, 0].max() - FOOTPRINT[:, 0].min())  # nose up is negative
    q = np.array(model.key("home").qpos, np.float64)
    q[0:3] = (case.x, case.y, 0.5 * (front + rear) + q[2] + drop_height)
    cy, sy, cp, sp = np.cos(case.yaw / 2), np.sin(case.yaw / 2), np.cos(pitch / 2), np.sin(pitch / 2)
    q[3:7] = (cy * cp, -sy * sp, cy * sp, sy * cp)  # yaw then pitch (z-y intrinsic)
    return q


def reference(
    cfg: EnvConfig, case: DropCase, seconds: float = SECONDS, drop_height: float = DROP_HEIGHT
) -> dict[str, np.ndarray]:
    """C MuJoCo, float64, dt = 1 ms, 100 Newton iterations: final qpos and final speed of the trunk."""
    t = cfg.terrain
    physics = dataclasses.replace(cfg.physics, timestep=0.001, iterations=100, ls_iterations=50)
    model = robot.build_model(physics, t.cells, t.half_extent, t.max_height)
    heights = heights_for(cfg, case)
    model.hfield_data[:] = terrain_lib.to_elevation(heights, t.max_height).ravel()
    data = mujoco.MjData(model)
    data.qpos[:] = initial_qpos(model, cfg, heights, case, drop_height)
    data.ctrl[:] = model.key("home").qpos[7:]
    mujoco.mj_step(model, data, nstep=int(round(seconds / physics.timestep)))
    return {"qpos": data.qpos.copy(), "speed": np.linalg.norm(data.qvel[0:3])}


def mjx_drops(
    cfg: EnvConfig,
    cases: tuple[DropCase, ...] = CASES,
    seconds: float = SECONDS,
    drop_height: float | tuple[float, ...] = DROP_HEIGHT,
) -> dict[str, np.ndarray]:
    """MJX with cfg.physics, all cases in one vmapped, jitted call: final qpos [n, nq] and max trunk z [n].
    `drop_height` is one for every case or one per case."""
    t = cfg.terrain
    model = robot.build_model(cfg.physics, t.cells, t.half_extent, t.max_height)
    mx = robot.to_mjx(model)  # the env's MJX model
    drops = (drop_height,) * len(cases) if np.isscalar(drop_height) else tuple(drop_height)
    if len(drops) != len(cases):
        raise ValueError(f"{len(drops)} drop heights for {len(cases)} cases")
    hfields, qpos0 = [], []
    for case, drop in zip(cases, drops):
        heights = heights_for(cfg, case)
        hfields.append(terrain_lib.to_elevation(heights, t.max_height).ravel())
        qpos0.append(initial_qpos(model, cfg, heights, case, drop))
    home_ctrl = jnp.asarray(model.key("home").qpos[7:], jnp.float32)
    steps = int(round(seconds / cfg.physics.timestep))

    @jax.jit
    @jax.vmap
    def simulate(hfield: jax.Array, qpos: jax.Array) -> tuple[jax.Array, jax.Array]:
        m = mx.replace(hfield_data=hfield)
        d = mjx.make_data(m, impl="jax").replace(qpos=qpos, ctrl=home_ctrl)

        def body(d: mjx.Data, _: None) -> tuple[mjx.Data, jax.Array]:
            d = mjx.step(m, d)
            return d, d.qpos[2]

        d, z = jax.lax.scan(body, d, None, steps)
        return d.qpos, jnp.max(z)

    qpos, zmax = simulate(jnp.asarray(np.stack(hfields), jnp.float32), jnp.asarray(np.stack(qpos0), jnp.float32))
    return {"qpos": np.asarray(qpos), "zmax": np.asarray(zmax), "z0": np.stack(qpos0)[:, 2]}
