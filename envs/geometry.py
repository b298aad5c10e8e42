"""Body-terrain clearance, for falls and leg collisions the physics does not model (any array namespace).

Only the feet collide physically (sphere-height-field pairs are MJX's cheapest). The trunk, hips, knees and
shanks are checked here against the same height map the physics uses: a trunk or hip point below the terrain
is a fall; a knee or shank point below it is a collision (penalized) and, deeper than a threshold, a fall.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from envs import robot
from envs import terrain as terrain_lib
from envs.config import EnvConfig
from envs.observations import quat_to_matrix, to_world


def _depth(xp: Any, cfg: EnvConfig, heights: Any, points: Any, radii: Any) -> Any:
    """How far each sphere (centres `points` [*B, n, 3], radii [n]) reaches below the terrain [m] (< 0: clear)."""
    t = cfg.terrain
    h = terrain_lib.height_at(xp, heights, points[..., 0], points[..., 1], t.half_extent, t.cell)
    return h - (points[..., 2] - radii)


def body_depth(xp: Any, cfg: EnvConfig, heights: Any, qpos: Any) -> Any:
    """Penetration of the trunk/hip points [*B, 12] (> 0 is a fall), from the free joint's pose."""
    rot = quat_to_matrix(xp, qpos[..., 3:7])[..., None, :, :]  # [*B, 1, 3, 3]
    pts = qpos[..., None, 0:3] + to_world(xp, rot, xp.asarray(robot.BODY_POINTS))
    return _depth(xp, cfg, heights, pts, robot.BODY_RADII)


def shank_depth(xp: Any, cfg: EnvConfig, heights: Any, calf_pos: Any, calf_mat: Any) -> Any:
    """Penetration of the knee/shank points [*B, 12] given the calves' positions [*B, 4, 3], rotations
    [*B, 4, 3, 3]."""
    local = xp.asarray(robot.SHANK_POINTS)  # [3 points, 3]
    pts = calf_pos[..., :, None, :] + to_world(xp, calf_mat[..., :, None, :, :], local)  # [*B, 4, 3, 3]
    pts = xp.reshape(pts, (*pts.shape[:-3], -1, 3))
    return _depth(xp, cfg, heights, pts, np.tile(robot.SHANK_RADII, 4))


def foot_clearance(xp: Any, cfg: EnvConfig, heights: Any, foot_pos: Any, foot_radius: Any) -> Any:
    """Height of each foot sphere's bottom above the terrain under its centre [*B, 4] [m] (< 0: pressed in), given
    the spheres' centres [*B, 4, 3] and radii [4]."""
    return -_depth(xp, cfg, heights, foot_pos, foot_radius)
