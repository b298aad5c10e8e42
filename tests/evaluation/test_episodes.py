"""Every episode draws its map, robot, pushes and noise from its whole identity; the splits never share one."""

from __future__ import annotations

import numpy as np

import envs
from envs import randomize
from evaluation import episodes
from tests.helpers import smoke_config


def test_every_stream_of_every_episode_has_its_own_seed() -> None:
    full = episodes.suite(full=True, split="dev") + episodes.suite(full=True, split="test")
    assert {ep.command for ep in full} == set(episodes.COMMANDS)
    for stream in episodes.STREAMS:
        seeds = [episodes.identity_seed(ep, stream) for ep in full]
        assert len(set(seeds)) == len(full), stream  # no two episodes of either split share a draw
    ep = full[17]
    assert episodes.identity_seed(ep, "robot") == episodes.identity_seed(episodes.Episode(**ep.__dict__), "robot")
    assert len({episodes.identity_seed(ep, s) for s in episodes.STREAMS}) == len(episodes.STREAMS)


def test_episodes_with_one_seed_get_different_robots() -> None:
    """The same seed on two terrains or two commands is two robots (the seed alone once decided it)."""
    cfg = smoke_config()
    a, b, c = (episodes.Episode(t, 3, 0, cmd) for t, cmd in ((0, "forward"), (4, "forward"), (0, "lateral")))
    robots = [randomize.privileged_parts(episodes.episode_dr(cfg, ep, nominal=False)) for ep in (a, b, c)]
    for other in robots[1:]:
        assert not np.allclose(robots[0]["friction"], other["friction"])
    nominal = randomize.privileged_parts(episodes.episode_dr(cfg, a, nominal=True))
    standard = randomize.privileged_parts(randomize.to_numpy(randomize.nominal()))
    assert all(np.array_equal(nominal[k], standard[k]) for k in standard)


def test_segments_and_their_commands() -> None:
    ep = episodes.Episode(0, 0, 0, "change")
    k = round(episodes.CHANGE_AT * 1000)
    assert [episodes.segment_at(ep, t, 1000) for t in (0, k - 1, k, 999)] == [0, 0, 1, 1]
    command, heading = episodes.command_at(ep, 1)
    np.testing.assert_allclose(command, [0.0, 0.4, 0.0])
    assert heading == episodes.HEADING
    assert np.isnan(episodes.command_at(episodes.Episode(0, 0, 0, "turning"), 0)[1])  # turning holds no heading


def test_the_command_changes_while_a_walking_robot_is_still_on_the_map() -> None:
    """At the default config's speeds and map, `change`'s forward segment ends with the robot well inside the
    edge zone's bound (at most 90% of the way there), and its sidestep has room to run for seconds."""
    cfg = envs.EnvConfig()
    (forward, _), (sideways, _) = (episodes.command_at(episodes.Episode(0, 0, 0, "change"), k) for k in (0, 1))
    room = cfg.terrain.half_extent - cfg.edge_margin  # [m] from the start to the edge zone, ahead or to the side
    change_s = episodes.CHANGE_AT * cfg.episode_s
    assert forward[0] * change_s <= 0.9 * room
    assert room / sideways[1] >= 5.0 and change_s + room / sideways[1] < cfg.episode_s
