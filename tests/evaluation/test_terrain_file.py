"""User height maps: malformed files are one-line errors; .png grey levels scale to heights."""

from __future__ import annotations

import pathlib

import numpy as np
import pytest

from evaluation import terrain_file


def write(tmp_path: pathlib.Path, name: str, array: np.ndarray) -> str:
    path = tmp_path / name
    np.save(path, array)
    return str(path)


@pytest.mark.parametrize(
    "array, message",
    [
        (np.zeros((40, 40, 2)), "must be 2-D"),
        (np.where(np.eye(40) > 0, np.nan, 0.0), "NaN or infinite"),
        (np.full((40, 40), np.inf), "NaN or infinite"),
        (np.zeros((10, 10)), "need at least"),
        (np.array([["a"] * 30] * 30), "must be numbers"),
    ],
    ids=["rank", "nan", "inf", "small", "strings"],
)
def test_malformed_user_maps_are_one_line_errors(tmp_path: pathlib.Path, array: np.ndarray, message: str) -> None:
    with pytest.raises(terrain_file.TerrainFileError, match=message) as err:
        terrain_file.load(write(tmp_path, "map.npy", array), cell=0.1)
    assert "\n" not in str(err.value)


def test_unreadable_and_missing_user_maps(tmp_path: pathlib.Path) -> None:
    bad = tmp_path / "map.npy"
    bad.write_bytes(b"not a numpy file")
    with pytest.raises(terrain_file.TerrainFileError, match="cannot read"):
        terrain_file.load(bad, cell=0.1)
    with pytest.raises(terrain_file.TerrainFileError, match="no such file"):
        terrain_file.load(tmp_path / "nope.npy", cell=0.1)
    (tmp_path / "map.txt").write_text("1 2 3")
    with pytest.raises(terrain_file.TerrainFileError, match="unsupported extension"):
        terrain_file.load(tmp_path / "map.txt", cell=0.1)


def test_png_user_map_scales_grey_levels(tmp_path: pathlib.Path) -> None:
    from PIL import Image

    img = np.zeros((30, 40), np.uint8)
    img[:, 20:] = 255
    Image.fromarray(img).save(tmp_path / "map.png")
    h = terrain_file.load(tmp_path / "map.png", cell=0.1, png_height=0.2)
    assert h.shape == (30, 40) and h.max() == pytest.approx(0.2) and h.min() == 0.0
    sq = terrain_file.pad_square(h)
    assert sq.shape == (40, 40) and np.all(sq[0] == sq[5])  # padded with edge rows, no cliff
