"""One episode rendered to an .mp4 with MuJoCo's offscreen renderer (EGL or OSMesa)."""

from __future__ import annotations

import numpy as np

from envs.config import EnvConfig
from evaluation.episodes import Episode, command_at, episode_dr, episode_map, segment_at, start_qpos
from evaluation.policy import PolicyFactory


def render_video(cfg: EnvConfig, factory: PolicyFactory, ep: Episode, path: str, nominal: bool) -> str | None:
    """Render one episode with mujoco.Renderer (EGL/OSMesa); None, with a one-line message, if no GL exists."""
    import mujoco

    from envs.twin import MujocoTwin

    twin = MujocoTwin(cfg, 1)
    heights = episode_map(cfg, ep)[None]
    qpos = start_qpos(cfg, [ep], heights, twin.home_qpos)
    command, heading = command_at(ep, 0)
    obs = twin.reset(heights, [episode_dr(cfg, ep, nominal)], qpos, command[None], heading=np.array([heading]))
    try:  # created after reset: the renderer uploads the height field it finds in the model
        renderer = mujoco.Renderer(twin.models[0], height=360, width=640)
    except Exception as e:  # no OpenGL context: GLFW, EGL and OSMesa fail in different ways
        print(f"no video: MuJoCo could not create an OpenGL context ({type(e).__name__}); try MUJOCO_GL=egl or osmesa")
        return None
    import mediapy

    policy = factory()
    frames, first = [], np.ones(1, bool)
    for t in range(cfg.episode_steps):
        actions = np.asarray(policy(obs, first))
        k = segment_at(ep, t + 1, cfg.episode_steps)
        if k != segment_at(ep, t, cfg.episode_steps):  # the next segment's command, observed at once (as the suite)
            twin.set_command(0, *command_at(ep, k))
        obs, info = twin.step(actions)
        first[:] = False
        if t % 2 == 0:
            renderer.update_scene(twin.datas[0], camera="track")
            frames.append(renderer.render())
        if info.fell[0] or info.edge[0]:
            break
    mediapy.write_video(path, frames, fps=int(round(1 / (2 * cfg.ctrl_dt))))
    return path
