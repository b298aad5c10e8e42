"""Load MuJoCo Playground's Go1 joystick env offline, for baselines only (never imported by the project).

Playground's Go1 XMLs reference five visual-only meshes from mujoco_menagerie, which it would `git clone` at
load time. They have no collision geometry and no inertia (the bodies carry explicit <inertial>), so tiny
placeholder STLs written to a temporary directory leave the physics unchanged. No Playground code is copied.
"""

from __future__ import annotations

import contextlib
import io
import pathlib
import struct
import tempfile

_MESHES = ("trunk", "hip", "thigh_mirror", "calf", "thigh")


def _tetrahedron_stl() -> bytes:
    """A closed tetrahedron as binary STL (MuJoCo reads only binary STL)."""
    v = [(0.0, 0.0, 0.0), (0.01, 0.0, 0.0), (0.0, 0.01, 0.0), (0.0, 0.0, 0.01)]
    faces = [(0, 2, 1), (0, 1, 3), (0, 3, 2), (1, 2, 3)]
    out = bytearray(b"placeholder".ljust(80, b" ")) + struct.pack("<I", len(faces))
    for f in faces:
        out += struct.pack("<3f", 0.0, 0.0, 0.0)  # normal: MuJoCo recomputes it
        for i in f:
            out += struct.pack("<3f", *v[i])
        out += struct.pack("<H", 0)
    return bytes(out)


def go1_joystick(task: str = "rough_terrain"):
    """Return Playground's `Go1Joystick(task)` with `impl="jax"`, built without network access."""
    with contextlib.redirect_stdout(io.StringIO()):  # silence "Failed to import warp"
        from etils import epath
        from mujoco_playground._src import mjx_env
        from mujoco_playground._src.locomotion.go1 import joystick

    root = pathlib.Path(tempfile.mkdtemp(prefix="menagerie_placeholder_"))
    assets = root / "unitree_go1" / "assets"
    assets.mkdir(parents=True)
    for name in _MESHES:
        (assets / f"{name}.stl").write_bytes(_tetrahedron_stl())
    mjx_env.MENAGERIE_PATH = epath.Path(root)  # read by go1.base.get_assets() at construction
    return joystick.Joystick(task=task, config_overrides={"impl": "jax"})
