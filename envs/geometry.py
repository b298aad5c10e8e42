"""Body-terrain clearance, for falls and leg collisions the physics does not model (any array namespace).

Only the feet collide physically (sphere-height-field pairs are MJX's cheapest). The trunk, hips, knees and
shanks are checked here against the same height map the physics uses: a trunk or hip point below the terrain
is a fall; a knee or shank point below it is a collision (penalized) and, deeper than a threshold, a fall.
"""

from __future__ import annotations

from typing import Any

from envs import robot
from envs import terrain as terrain_lib
from envs.config import EnvConfig
from envs.observations import quat_rotate


def _depth(xp: Any, cfg: EnvConfig, heights: Any, points: Any, radii: Any) -> Any:
    """How far each sphere (centre `points` [n, 3], radius `radii`) reaches below the terrain [m] (< 0: clear)."""
    t = cfg.terrain
    h = terrain_lib.height_at(xp, heights, points[:, 0], points[:, 1], t.half_extent, t.cell)
    return h - (points[:, 2] - radii)


def body_depth(xp: Any, cfg: EnvConfig, heights: Any, qpos: Any) -> Any:
    """Penetration of the trunk/hip points [12] (> 0 is a fall), from the free joint's pose."""
    pts = qpos[0:3] + quat_rotate(xp, qpos[3:7], xp.asarray(robot.BODY_POINTS))
    return _depth(xp, cfg, heights, pts, xp.asarray(robot.BODY_RADII))


def shank_depth(xp: Any, cfg: EnvConfig, heights: Any, calf_pos: Any, calf_mat: Any) -> Any:
    """Penetration of the knee/shank points [4 * 3] given the calf bodies' positions [4, 3], rotations [4, 3, 3]."""
    local = xp.asarray(robot.SHANK_POINTS)  # [3, 3]
    pts = calf_pos[:, None, :] + xp.einsum("lij,pj->lpi", calf_mat, local)  # [4, 3, 3]
    radii = xp.tile(xp.asarray(robot.SHANK_RADII), 4)
    return _depth(xp, cfg, heights, xp.reshape(pts, (-1, 3)), radii)
