"""The Go1-class robot: names, nominal gains, the default pose, and the MuJoCo model with its terrain.

`build_model` is the single place where the MJCF (envs/assets/go1.xml) meets the config: it adds the height
field the terrain generator fills, and writes the physics options. The MJX env and the CPU twin both call it,
so they simulate the same model.
"""

from __future__ import annotations

import pathlib
from dataclasses import dataclass
from typing import TYPE_CHECKING

import mujoco
import numpy as np

if TYPE_CHECKING:
    from mujoco import mjx

ASSET = pathlib.Path(__file__).parent / "assets" / "go1.xml"

LEGS = ("FR", "FL", "RR", "RL")
JOINTS = tuple(f"{leg}_{part}_joint" for leg in LEGS for part in ("hip", "thigh", "calf"))
FEET = tuple(f"{leg}_foot" for leg in LEGS)
KNEES = tuple(f"{leg}_knee" for leg in LEGS)
HIPS = tuple(f"{leg}_hip" for leg in LEGS)
TRUNK = "trunk"
TERRAIN = "terrain"
NUM_JOINTS = 12

# Points on the trunk and hips (trunk frame, [m]) that must stay above the terrain: the trunk box corners
# (half-size 0.1881 x 0.04675 x 0.057 plus the head) and the hip motors. Below the ground means a fall.
BODY_POINTS = np.array(
    [[sx * 0.24, sy * 0.06, sz * 0.057] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]
    + [[sx * 0.1881, sy * 0.13, 0.0] for sx in (-1, 1) for sy in (-1, 1)],
    dtype=np.float32,
)
BODY_RADII = np.array([0.0] * 8 + [0.046] * 4, dtype=np.float32)  # [m] clearance kept around each point

# Points along each calf (calf frame, [m]) standing in for knee/shank collision geometry, and their radii.
# The foot sphere sits at z = -0.213; the shank points stop short of it.
CALVES = tuple(f"{leg}_calf" for leg in LEGS)
SHANK_POINTS = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, -0.07], [0.0, 0.0, -0.14]], dtype=np.float32)
SHANK_RADII = np.array([0.025, 0.015, 0.015], dtype=np.float32)


@dataclass(frozen=True)
class PhysicsConfig:
    """Simulation settings, chosen by benchmarks/physics_settings.py and kept by tests/envs/test_physics.py.

    The cheapest setting whose MJX drops settle where converged C MuJoCo settles (benchmarks/RESULTS.md)."""

    timestep: float = 0.005
    """Physics step [s] (legged_gym's); control runs at EnvConfig.ctrl_dt, i.e. ctrl_dt / timestep substeps."""
    iterations: int = 2
    """Newton solver iterations. 1 (Playground's value) also settles, but drifts 2-4x more after a hard drop."""
    ls_iterations: int = 4
    """Line-search iterations of the Newton solver."""
    kp: float = 30.0
    """Nominal PD stiffness of every joint servo [N*m/rad]."""
    kd: float = 0.8
    """Nominal PD damping of every joint servo [N*m*s/rad]."""
    knee_contacts: bool = True
    """Knee bumper spheres collide with the terrain. Off, only the feet do (as in Playground's Go1): half the
    contacts and 1.3x the env-steps/s on an H100, but a knee meeting a step is then caught only by the geometric
    shank check (penalised, and a fall past EnvConfig.shank_fall_depth). Changing it changes the physics: retrain
    the teacher (checkpoints/feet_only has one; benchmarks/RESULTS.md compares the two)."""
    knee_condim: int = 3
    """Contact dimensionality of the knee bumpers on the terrain: 3 (normal + friction, like the feet) or 1
    (normal only: a knee is stopped, not held, by the ground; 1 constraint row per contact instead of 4)."""
    max_contact_points: int = 8
    """MJX's `max_contact_points` (0: no limit): keep at most this many contacts of each contact dimensionality
    per step, the deepest. MJX's sphere-height-field collider emits 4 contact slots per sphere (a contact
    manifold), so 4 feet and 4 knees fill 32 condim-3 slots = 128 constraint rows, most of them inactive
    duplicates; 8 settles as the uncapped env does, 4 does not (benchmarks/RESULTS.md, "MJX's contact cap").
    C MuJoCo (the CPU twin) has no such limit and ignores it."""


def build_model(physics: PhysicsConfig, map_cells: int, half_extent: float, max_height: float) -> mujoco.MjModel:
    """Compile the robot with a square height field of `map_cells` x `map_cells` samples.

    The height field spans [-half_extent, half_extent]^2 in x and y. MuJoCo stores elevations in [0, 1] scaled
    by `size[2]`; we map heights h in [-max_height, max_height] [m] to elevations (h + max_height) / (2 max_height)
    and lower the geom by max_height, so a stored height of 0 m sits at z = 0 (see terrain.to_elevation).
    """
    spec = mujoco.MjSpec.from_file(str(ASSET))
    spec.option.timestep = physics.timestep
    spec.option.iterations = physics.iterations
    spec.option.ls_iterations = physics.ls_iterations
    # C MuJoCo's native convex collider (its default since 3.2) lets a foot sphere wedge into a stair riser's
    # steep height-field prism, held there by ~1 kN of contact force: the teacher climbed 0/12 stairs-up
    # episodes in C MuJoCo but 12/12 with libccd, as in MJX, whose collider is its own (benchmarks/RESULTS.md,
    # "C MuJoCo's convex collider"). MJX ignores the flag.
    spec.option.disableflags |= mujoco.mjtDisableBit.mjDSBL_NATIVECCD
    spec.add_hfield(
        name=TERRAIN,
        size=[half_extent, half_extent, 2.0 * max_height, 0.05],
        nrow=map_cells,
        ncol=map_cells,
        userdata=[0.5] * (map_cells * map_cells),
    )
    spec.worldbody.add_geom(
        name=TERRAIN,
        type=mujoco.mjtGeom.mjGEOM_HFIELD,
        hfieldname=TERRAIN,
        pos=[0.0, 0.0, -max_height],
        contype=1,
        conaffinity=0,
        condim=3,
        priority=1,  # the terrain's friction wins over the feet's, so one number randomizes it
        friction=[1.0, 0.005, 0.0001],
        rgba=[0.55, 0.6, 0.65, 1.0],
    )
    for name in KNEES:
        if not physics.knee_contacts:
            spec.geom(name).conaffinity = 0
        if physics.knee_condim != 3:
            # The higher priority geom's condim wins (the terrain has priority 1 so that its friction wins).
            spec.geom(name).condim = physics.knee_condim
            spec.geom(name).priority = 2
    if physics.max_contact_points > 0:
        # MJX (mjx/_src/collision_driver.py) reads this tuning knob from a custom numeric of the model.
        spec.add_numeric(name="max_contact_points", data=[physics.max_contact_points])
    model = spec.compile()
    model.actuator_gainprm[:, 0] = physics.kp
    model.actuator_biasprm[:, 1] = -physics.kp
    model.actuator_biasprm[:, 2] = -physics.kd
    return model


def to_mjx(model: mujoco.MjModel) -> mjx.Model:
    """The MJX model every MJX simulation here runs (the env, the settling test): MuJoCo's JAX implementation
    with the sensors off. No observation reads sensordata (they come from qpos, qvel and the contact solution),
    so MJX skips the MJCF's sensors, kept for viewers and plain-MuJoCo users: its accelerometer alone is one more
    RNE pass with every contact force, each substep (benchmarks/physics_profile.py prices it).
    """
    from mujoco import mjx  # here, not at the top: the C MuJoCo twin imports this module and never needs mjx

    mx = mjx.put_model(model, impl="jax")
    return mx.replace(opt=mx.opt.replace(disableflags=mx.opt.disableflags | mjx.DisableBit.SENSOR))


def default_pose(model: mujoco.MjModel) -> np.ndarray:
    """Joint angles of the 'home' keyframe [rad], shape [12]."""
    return np.array(model.key("home").qpos[7:], dtype=np.float32)


def ids(model: mujoco.MjModel, kind: mujoco.mjtObj, names: tuple[str, ...]) -> np.ndarray:
    """Ids of named objects, in the given order."""
    return np.array([mujoco.mj_name2id(model, kind, n) for n in names], dtype=np.int32)
