"""User height maps for evaluation: `.npy` (heights in metres) or `.png` (grey levels scaled to a height).

A malformed map is a one-line `TerrainFileError` that says what is wrong and what is accepted. Maps are padded
to a square with their edge values (no cliff at the border) so the twin's square height field can hold them.
"""

from __future__ import annotations

import dataclasses
import pathlib

import numpy as np

from envs.config import EnvConfig

MIN_SIDE_M = 2.0  # [m] the robot (0.6 m) plus its height scan (+-0.8 m) must fit


class TerrainFileError(ValueError):
    """The user's height map cannot be used; the message names the file and the problem."""


def load(path: str | pathlib.Path, cell: float, png_height: float = 1.0) -> np.ndarray:
    """Heights [m] as a float32 [rows, cols] array, validated."""
    path = pathlib.Path(path)
    if not path.is_file():
        raise TerrainFileError(f"{path}: no such file (give a .npy of heights in metres or a grey .png)")
    suffix = path.suffix.lower()
    try:
        if suffix == ".npy":
            heights = np.load(path, allow_pickle=False)
        elif suffix == ".png":
            from PIL import Image

            with Image.open(path) as im:
                img = np.asarray(im.convert("L") if im.mode in ("RGB", "RGBA", "P", "LA") else im)
            full_scale = {np.dtype(np.uint8): 255.0, np.dtype(np.uint16): 65535.0}.get(img.dtype)
            if full_scale is None:  # 32-bit integer or float images: their own maximum is full scale
                full_scale = max(float(np.max(img)), 1e-12)
            heights = img.astype(np.float64) / full_scale * png_height  # full-scale grey = png_height
        else:
            raise TerrainFileError(f"{path}: unsupported extension {suffix!r} (use .npy or .png)")
    except TerrainFileError:
        raise
    except Exception as e:  # numpy/PIL raise many types for unreadable files
        raise TerrainFileError(f"{path}: cannot read it as {suffix[1:]} ({type(e).__name__}: {e})") from e
    if heights.ndim != 2:
        raise TerrainFileError(f"{path}: a height map must be 2-D [rows, cols], got shape {heights.shape}")
    if not np.issubdtype(heights.dtype, np.number):
        raise TerrainFileError(f"{path}: heights must be numbers, got dtype {heights.dtype}")
    if not np.all(np.isfinite(heights)):
        raise TerrainFileError(f"{path}: {int(np.sum(~np.isfinite(heights)))} heights are NaN or infinite")
    if cell <= 0:
        raise TerrainFileError(f"--terrain-cell must be > 0 m, got {cell}")
    side = (min(heights.shape) - 1) * cell
    if side < MIN_SIDE_M:
        raise TerrainFileError(
            f"{path}: {heights.shape[0]} x {heights.shape[1]} cells of {cell} m is {side:.2f} m across; the robot "
            f"and its height scan need at least {MIN_SIDE_M} m (more cells or a larger --terrain-cell)"
        )
    return heights.astype(np.float32)


def pad_square(heights: np.ndarray) -> np.ndarray:
    """Pad to a square with edge values, keeping the map centred."""
    rows, cols = heights.shape
    n = max(rows, cols)
    pr, pc = n - rows, n - cols
    return np.pad(heights, ((pr // 2, pr - pr // 2), (pc // 2, pc - pc // 2)), mode="edge")


def config_for(base: EnvConfig, heights: np.ndarray, cell: float) -> EnvConfig:
    """An env config whose terrain grid holds this (square) map and its height range."""
    n = heights.shape[0]
    terrain = dataclasses.replace(
        base.terrain,
        size=(n - 1) * cell,
        cell=cell,
        platform=min(1.0, 0.25 * (n - 1) * cell),
        height_limit=float(np.abs(heights).max()) + 0.1,
    )
    margin = min(base.edge_margin, 0.2 * terrain.size)
    return dataclasses.replace(base, terrain=terrain, edge_margin=margin)
