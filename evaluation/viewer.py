"""`train.py view`: one policy walking in the C MuJoCo twin inside MuJoCo's interactive viewer, its velocity
command steered from the keyboard; without a display it says so in one line (`train.py eval --video` is the
headless way to look at a rollout).

Keys (GLFW codes; the viewer keeps its own keys, e.g. space pauses):
    up / down            forward velocity +- 0.1 m/s
    page up / page down  lateral velocity +- 0.1 m/s (left positive)
    left / right         yaw rate +- 0.1 rad/s (left positive)
    home                 stop (zero command)
The robot restarts at the start when it falls or reaches the map's edge.
"""

from __future__ import annotations

import os
import queue
import sys
import time
from dataclasses import dataclass

import numpy as np

from envs.config import CommandConfig, EnvConfig
from envs.terrain import TerrainName
from evaluation.episodes import Episode, episode_dr, episode_map, nominal_config, start_qpos
from evaluation.policy import PolicyFactory

STEP = 0.1  # command change per key press [m/s or rad/s]
KEYS: dict[int, tuple[int, float]] = {  # GLFW key code -> (command entry, change)
    265: (0, +STEP),  # up
    264: (0, -STEP),  # down
    266: (1, +STEP),  # page up
    267: (1, -STEP),  # page down
    263: (2, +STEP),  # left
    262: (2, -STEP),  # right
}
STOP = 268  # home


@dataclass(frozen=True)
class ViewRun:
    """`train.py view`: watch a policy walk in MuJoCo's viewer on the CPU twin, steering it from the keyboard
    (up/down: forward speed, page up/down: sideways, left/right: turn, home: stop)."""

    policy: str
    """A checkpoint directory, an exported .onnx/.npz, or a `module:function` policy factory."""
    terrain: TerrainName = "stairs_up"
    """Terrain type of the generated map."""
    level: int = 5
    """Difficulty level of the generated map."""
    seed: int = 0
    """Which map, robot and noise of that terrain and level (the dev split's episode of this seed)."""
    terrain_file: str = ""
    """Walk on this height map instead (.npy of heights in metres, or a grey .png)."""
    terrain_cell: float = 0.1
    """Metres per cell of --terrain-file."""
    terrain_height: float = 1.0
    """Height of a .png's full-scale grey level [m]."""
    command: tuple[float, float, float] = (0.5, 0.0, 0.0)
    """The command at the start: vx [m/s], vy [m/s], yaw rate [rad/s]."""
    nominal: bool = False
    """No observation noise, the nominal robot (default: as in training; the viewer applies no pushes)."""
    steps: int = 0
    """Stop after this many control steps (0: until the window closes)."""


def steer(command: np.ndarray, key: int, limits: CommandConfig) -> np.ndarray:
    """The command after a key press: one entry moved by STEP within the env's command ranges; STOP zeroes it;
    other keys change nothing."""
    if key == STOP:
        return np.zeros(3, np.float32)
    if key not in KEYS:
        return command
    i, delta = KEYS[key]
    lo, hi = (limits.lin_vel_x, limits.lin_vel_y, limits.yaw_rate)[i]
    out = np.array(command, np.float32)
    out[i] = np.clip(round(float(out[i]) + delta, 6), lo, hi)
    return out


class Walker:
    """One policy walking one episode's map in the C twin, restarting when it falls or leaves the map; the
    command is the walker's (no held heading: the yaw rate is the command's own)."""

    def __init__(self, cfg: EnvConfig, factory: PolicyFactory, ep: Episode, nominal: bool, command: np.ndarray):
        from envs.twin import MujocoTwin

        self.cfg, self.ep, self.nominal = nominal_config(cfg) if nominal else cfg, ep, nominal
        self.twin = MujocoTwin(self.cfg, 1)
        self.heights = episode_map(cfg, ep)[None]
        self.policy = factory()
        self.command = np.asarray(command, np.float32)
        self.restarts = 0
        self.reset()

    def reset(self) -> None:
        qpos = start_qpos(self.cfg, [self.ep], self.heights, self.twin.home_qpos)
        dr = [episode_dr(self.cfg, self.ep, self.nominal)]
        self.obs = self.twin.reset(self.heights, dr, qpos, self.command[None], heading=np.array([np.nan]))
        self.first = np.ones(1, bool)

    def set_command(self, command: np.ndarray) -> None:
        self.command = np.asarray(command, np.float32)
        self.twin.set_command(0, self.command, np.nan)

    def step(self) -> bool:
        """One control step; True if the episode ended (fall or map edge) and the walker restarted."""
        self.obs, info = self.twin.step(np.asarray(self.policy(self.obs, self.first)))
        self.first[:] = False
        if info.fell[0] or info.edge[0]:
            self.restarts += 1
            self.reset()
            return True
        return False


def display_problem() -> str | None:
    """Why no interactive window can open here, or None."""
    if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        return "no display here (DISPLAY and WAYLAND_DISPLAY are unset)"
    if os.environ.get("MUJOCO_GL", "glfw") not in ("glfw", ""):
        return f"MUJOCO_GL={os.environ['MUJOCO_GL']} renders offscreen only; the viewer needs glfw"
    return None


def view(cfg: EnvConfig, factory: PolicyFactory, ep: Episode, run: ViewRun) -> int:
    """Open the viewer and walk until it closes (or `run.steps`); 1, with a one-line message, without a display."""
    problem = display_problem()
    if problem:
        print(f"view: {problem}; record a rollout instead: python train.py eval --policy {run.policy} --video out.mp4")
        return 1
    import mujoco.viewer

    walker = Walker(cfg, factory, ep, run.nominal, np.asarray(run.command, np.float32))
    keys: queue.SimpleQueue[int] = queue.SimpleQueue()  # filled by the viewer's thread, read by this loop
    try:
        handle = mujoco.viewer.launch_passive(walker.twin.models[0], walker.twin.datas[0], key_callback=keys.put)
    except Exception as e:  # GLFW fails in platform-specific ways (macOS needs `mjpython train.py view ...`)
        print(f"view: MuJoCo's viewer could not open ({type(e).__name__}: {e})")
        return 1
    print(__doc__.split("\n\n")[1])
    with handle:
        step = 0
        while handle.is_running() and (not run.steps or step < run.steps):
            start = time.perf_counter()
            while not keys.empty():
                walker.set_command(steer(walker.command, keys.get(), cfg.commands))
                print(f"command: vx {walker.command[0]:+.1f} vy {walker.command[1]:+.1f} yaw {walker.command[2]:+.1f}")
            with handle.lock():
                walker.step()
            handle.sync()
            step += 1
            time.sleep(max(0.0, cfg.ctrl_dt - (time.perf_counter() - start)))  # real time
    return 0
