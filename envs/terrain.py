"""Procedural terrain: one square height map per env, graded in difficulty, generated in pure JAX.

Every map is `cells x cells` heights [m] on a regular grid of spacing `cell` [m] centred on the origin, with a
flat square platform of side `platform` [m] at the centre where the robot starts. Heights are relative to the
platform (0 m). Types and their difficulty formulas, with d = level / (num_levels - 1) in [0, 1]:

| type          | shape                                                     | parameter at difficulty d          |
|---------------|-----------------------------------------------------------|------------------------------------|
| flat          | h = 0                                                     | -                                  |
| rough         | uniform noise on a 0.2 m lattice, linearly interpolated   | peak-to-peak a = 0.01 + 0.09 d [m] |
| slope         | pyramid, rises (or falls, 50/50) away from the platform   | rise/run s = 0.4 d                 |
| rough_slope   | slope(d) + rough noise                                    | s = 0.4 d, a = 0.02 + 0.04 d [m]   |
| stairs_up     | pyramid of square rings, tread 0.31 m, rising outwards    | riser r = 0.05 + 0.18 d [m]        |
| stairs_down   | the same rings falling outwards                           | riser r = 0.05 + 0.18 d [m]        |
| obstacles     | 20 random boxes, sides U(1, 2) m, height one of           | h_o = 0.05 + 0.2 d [m]             |
|               | {-h_o, -h_o/2, h_o/2, h_o}, the platform kept clear       |                                    |

These are legged_gym's terrain-curriculum ranges (its `terrain.py`), on maps of our own layout. "Rough" noise:
every lattice node draws U(-a/2, a/2), so a is the largest peak-to-peak height difference.

`height_at` reads a map at arbitrary points the way MuJoCo's collision sees it: MuJoCo splits every grid cell
into two triangles along the diagonal from (col, row) to (col + 1, row + 1), so the surface is piecewise linear
on those triangles. (A bilinear patch differs from it inside every non-planar cell, e.g. by up to r / 4 on a
stair edge; tests/envs/test_terrain.py checks our lookup against `mujoco.mj_ray`.) It is written once for any
array namespace (`jax.numpy` or `numpy`), so the MJX env and the CPU twin share it.
"""

from __future__ import annotations

import enum
import functools
import math
from dataclasses import dataclass
from typing import Any, Literal, get_args

import jax
import jax.numpy as jnp
import numpy as np


class TerrainType(enum.IntEnum):
    """Terrain types; the integer is stored per env in the env state."""

    FLAT = 0
    ROUGH = 1
    SLOPE = 2
    ROUGH_SLOPE = 3
    STAIRS_UP = 4
    STAIRS_DOWN = 5
    OBSTACLES = 6


TERRAIN_NAMES: tuple[str, ...] = tuple(t.name.lower() for t in TerrainType)
# The names as a type, for configs and the CLI (`--help` lists them, tyro rejects others).
TerrainName = Literal["flat", "rough", "slope", "rough_slope", "stairs_up", "stairs_down", "obstacles"]
assert get_args(TerrainName) == TERRAIN_NAMES, "TerrainName must list TerrainType's names in order"

STAIR_TREAD = 0.31  # [m] (legged_gym's step width)
ROUGH_LATTICE = 0.2  # [m] spacing of the random-height lattice
NUM_OBSTACLES = 20
OBSTACLE_SIDES = (1.0, 2.0)  # [m] range of box side lengths


@dataclass(frozen=True)
class TerrainConfig:
    """Size, resolution and mix of the per-env terrain maps."""

    size: float = 8.0
    """Side of each env's square map [m]; the robot starts at its centre."""
    cell: float = 0.05
    """Grid spacing [m]. Foot spheres (r = 0.023 m) touch 2 x 2 cells, so finer costs no collision time."""
    platform: float = 1.0
    """Side of the flat start platform at the centre [m]."""
    num_levels: int = 10
    """Difficulty levels 0 .. num_levels - 1 (d = level / (num_levels - 1))."""
    proportions: tuple[float, ...] = (0.05, 0.1, 0.1, 0.1, 0.2, 0.25, 0.2)
    """Share of envs per type, in TerrainType order (flat, rough, slope, rough_slope, stairs_up, stairs_down,
    obstacles). Normalized; a zero removes the type. Weighted to the two types the first shipped teacher missed
    90% on (stairs down, obstacles: it trained with 0.05, 0.15, 0.1, 0.1, 0.25, 0.2, 0.15; benchmarks/RESULTS.md)."""
    max_init_level: int = 4
    """Envs start at a random level in 0 .. max_init_level (legged_gym starts below 5)."""
    height_limit: float = 0.0
    """Bound on |height| the height field can hold [m]; 0 derives it from the generator's formulas."""
    bank_size: int = 16
    """Maps per (type, level) in the training map bank, generated once when the env is built; every reset
    draws one of them for its (type, level). 0 generates a fresh map at every reset instead (under vmap that
    means generating one for every env at every step, since auto-reset is a select; see benchmarks/RESULTS.md).
    Evaluation always generates fresh maps, so no evaluated map is ever trained on."""
    bank_seed: int = 0
    """Seed of the map bank."""

    @property
    def cells(self) -> int:
        """Samples per side of a map."""
        return int(round(self.size / self.cell)) + 1

    @property
    def half_extent(self) -> float:
        """Half the map side [m]."""
        return 0.5 * self.size

    @property
    def max_height(self) -> float:
        """Bound on |height| over every type and level [m], which fixes the height field's z scale."""
        if self.height_limit > 0:
            return self.height_limit
        rings = math.ceil((self.half_extent - 0.5 * self.platform) / STAIR_TREAD)
        stairs = rings * riser_height(1.0)
        slope = 0.4 * (self.half_extent - 0.5 * self.platform) + 0.5 * rough_slope_amplitude(1.0)
        obstacles = obstacle_height(1.0)
        return float(max(stairs, slope, obstacles, rough_amplitude(1.0))) + 0.1


def riser_height(d: Any) -> Any:
    """Stair riser [m] at difficulty d in [0, 1]."""
    return 0.05 + 0.18 * d


def slope_gradient(d: Any) -> Any:
    """Slope rise/run at difficulty d."""
    return 0.4 * d


def obstacle_height(d: Any) -> Any:
    """Largest obstacle height [m] at difficulty d."""
    return 0.05 + 0.2 * d


def rough_amplitude(d: Any) -> Any:
    """Peak-to-peak height of rough terrain [m] at difficulty d."""
    return 0.01 + 0.09 * d


def rough_slope_amplitude(d: Any) -> Any:
    """Peak-to-peak noise height on rough slopes [m] at difficulty d."""
    return 0.02 + 0.04 * d


def grid_xy(cfg: TerrainConfig) -> tuple[jax.Array, jax.Array]:
    """x and y of every map sample, each [cells, cells], indexed [row (y), col (x)] like MuJoCo's hfield."""
    axis = jnp.linspace(-cfg.half_extent, cfg.half_extent, cfg.cells)
    y, x = jnp.meshgrid(axis, axis, indexing="ij")
    return x, y


def _ring_distance(cfg: TerrainConfig, x: jax.Array, y: jax.Array) -> jax.Array:
    """Chebyshev distance beyond the platform's edge [m] (0 on the platform): pyramids are square."""
    return jnp.maximum(jnp.maximum(jnp.abs(x), jnp.abs(y)) - 0.5 * cfg.platform, 0.0)


def _rough(cfg: TerrainConfig, key: jax.Array, amplitude: jax.Array) -> jax.Array:
    """Uniform noise of peak-to-peak `amplitude` on a coarse lattice, linearly interpolated to the map grid."""
    n = int(round(cfg.size / ROUGH_LATTICE)) + 1
    lattice = jax.random.uniform(key, (n, n), minval=-0.5, maxval=0.5) * amplitude
    x, y = grid_xy(cfg)
    return height_at(jnp, lattice, x, y, cfg.half_extent, ROUGH_LATTICE)


def _obstacles(cfg: TerrainConfig, key: jax.Array, height: jax.Array) -> jax.Array:
    """Boxes with random centres, sides and heights; a later box overwrites an earlier one where they overlap."""
    k_centre, k_side, k_height = jax.random.split(key, 3)
    centre = jax.random.uniform(k_centre, (NUM_OBSTACLES, 2), minval=-cfg.half_extent, maxval=cfg.half_extent)
    half_side = 0.5 * jax.random.uniform(k_side, (NUM_OBSTACLES, 2), minval=OBSTACLE_SIDES[0], maxval=OBSTACLE_SIDES[1])
    levels = jnp.array([-1.0, -0.5, 0.5, 1.0])
    box_h = levels[jax.random.randint(k_height, (NUM_OBSTACLES,), 0, 4)] * height
    x, y = grid_xy(cfg)
    inside = (jnp.abs(x[None] - centre[:, 0, None, None]) <= half_side[:, 0, None, None]) & (
        jnp.abs(y[None] - centre[:, 1, None, None]) <= half_side[:, 1, None, None]
    )  # [K, cells, cells]
    # Index of the last box covering each sample (-1 for none) gives "later overwrites earlier" without a loop.
    last = jnp.max(jnp.where(inside, jnp.arange(NUM_OBSTACLES)[:, None, None], -1), axis=0)
    return jnp.where(last >= 0, box_h[jnp.maximum(last, 0)], 0.0)


def generate(cfg: TerrainConfig, key: jax.Array, terrain_type: jax.Array, level: jax.Array) -> jax.Array:
    """Height map [cells, cells] in metres for one env. Pure and jittable; `terrain_type`, `level` are int scalars.

    All types are computed and one is selected (under vmap a `lax.switch` would do the same); each is a few
    elementwise passes over the map, cheap next to the physics.
    """
    d = level.astype(jnp.float32) / (cfg.num_levels - 1)
    k_rough, k_sign, k_obst = jax.random.split(key, 3)
    x, y = grid_xy(cfg)
    ring = _ring_distance(cfg, x, y)
    sign = jnp.where(jax.random.bernoulli(k_sign), 1.0, -1.0)  # slope up or down
    steps = jnp.ceil(ring / STAIR_TREAD)
    on_platform = ring <= 0.0
    maps = jnp.stack(
        [
            jnp.zeros_like(x),  # FLAT
            jnp.where(on_platform, 0.0, _rough(cfg, k_rough, rough_amplitude(d))),  # ROUGH
            sign * slope_gradient(d) * ring,  # SLOPE
            sign * slope_gradient(d) * ring
            + jnp.where(on_platform, 0.0, _rough(cfg, k_rough, rough_slope_amplitude(d))),  # ROUGH_SLOPE
            steps * riser_height(d),  # STAIRS_UP
            -steps * riser_height(d),  # STAIRS_DOWN
            jnp.where(on_platform, 0.0, _obstacles(cfg, k_obst, obstacle_height(d))),  # OBSTACLES
        ]
    )
    return maps[terrain_type]


@functools.lru_cache(maxsize=4)  # envs built from one config (tests, eval workers) share one bank
def bank(cfg: TerrainConfig) -> jax.Array:
    """The training map bank: elevations (see `to_elevation`) [types, levels, bank_size, cells * cells].

    Map k of (type, level) is `generate(cfg, fold_in(fold_in(fold_in(PRNGKey(bank_seed), type), level), k), ...)`.
    Generated in batches so that the obstacle type's [20, cells, cells] intermediate stays small.
    """
    types, levels, k = len(TERRAIN_NAMES), cfg.num_levels, cfg.bank_size
    grid = jnp.meshgrid(jnp.arange(types), jnp.arange(levels), jnp.arange(k), indexing="ij")
    t, lv, i = (a.reshape(-1) for a in grid)
    root = jax.random.PRNGKey(cfg.bank_seed)

    def one(args: tuple[jax.Array, jax.Array, jax.Array]) -> jax.Array:
        tt, ll, kk = args
        key = jax.random.fold_in(jax.random.fold_in(jax.random.fold_in(root, tt), ll), kk)
        return to_elevation(generate(cfg, key, tt, ll), cfg.max_height).reshape(-1)

    maps = jax.jit(lambda xs: jax.lax.map(one, xs, batch_size=32))((t, lv, i))
    return maps.reshape(types, levels, k, -1)


def to_elevation(heights: Any, max_height: float) -> Any:
    """Heights [m] -> MuJoCo hfield elevations in [0, 1] (see robot.build_model)."""
    return (heights + max_height) / (2.0 * max_height)


def from_elevation(elevation: Any, max_height: float) -> Any:
    """MuJoCo hfield elevations in [0, 1] -> heights [m]."""
    return elevation * (2.0 * max_height) - max_height


def height_at(xp: Any, heights: Any, x: Any, y: Any, half_extent: float, cell: float) -> Any:
    """Terrain height [m] at points (x, y) [m] of a map `heights` [*B, rows, cols], as MuJoCo collides with it.

    `x`, `y` have shape [*B, *P] (any point shape, also scalars). Works with `xp` = numpy or jax.numpy; points
    beyond the map read the nearest edge (no cliff).
    """
    x, y = xp.asarray(x), xp.asarray(y)
    rows, cols = heights.shape[-2], heights.shape[-1]
    batch = tuple(heights.shape[:-2])
    points = tuple(x.shape[len(batch) :])
    u = xp.clip((x + half_extent) / cell, 0.0, cols - 1.0)
    v = xp.clip((y + half_extent) / cell, 0.0, rows - 1.0)
    c0 = xp.clip(xp.floor(u), 0, cols - 2).astype(xp.int32)
    r0 = xp.clip(xp.floor(v), 0, rows - 2).astype(xp.int32)
    fu = u - c0
    fv = v - r0
    flat = xp.reshape(heights, (*batch, rows * cols))
    # The four corners of every point's cell in one gather: (c, r), (c+1, r), (c, r+1), (c+1, r+1).
    idx = xp.reshape(r0 * cols + c0, (*batch, -1, 1)) + xp.asarray([0, 1, cols, cols + 1], xp.int32)
    corners = xp.reshape(xp.take_along_axis(flat, xp.reshape(idx, (*batch, -1)), axis=-1), (*batch, *points, 4))
    h00, h10, h01, h11 = corners[..., 0], corners[..., 1], corners[..., 2], corners[..., 3]
    lower = h00 + fu * (h10 - h00) + fv * (h11 - h10)  # triangle (c, r), (c+1, r), (c+1, r+1)
    upper = h00 + fv * (h01 - h00) + fu * (h11 - h01)  # triangle (c, r), (c, r+1), (c+1, r+1)
    return xp.where(fu >= fv, lower, upper)


def level_parameter(terrain_type: int, level: int, num_levels: int = 10) -> float:
    """The difficulty parameter of a type at a level (riser, gradient, height or amplitude), for reports."""
    d = level / (num_levels - 1)
    t = TerrainType(terrain_type)
    return float(
        {
            TerrainType.FLAT: 0.0,
            TerrainType.ROUGH: rough_amplitude(d),
            TerrainType.SLOPE: slope_gradient(d),
            TerrainType.ROUGH_SLOPE: slope_gradient(d),
            TerrainType.STAIRS_UP: riser_height(d),
            TerrainType.STAIRS_DOWN: riser_height(d),
            TerrainType.OBSTACLES: obstacle_height(d),
        }[t]
    )


def type_of_env(cfg: TerrainConfig, num_envs: int) -> np.ndarray:
    """Terrain type of each env index, laid out by `cfg.proportions` (deterministic, like legged_gym columns)."""
    p = np.asarray(cfg.proportions, dtype=np.float64)
    edges = np.cumsum(p / p.sum())
    frac = (np.arange(num_envs) + 0.5) / num_envs
    return np.searchsorted(edges, frac).astype(np.int32).clip(0, len(p) - 1)
