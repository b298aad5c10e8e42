"""The DAgger aggregation buffer, device-resident: D <- D U D_i, stored as frames, not windows.

The unit of storage is a *segment*: one env's rollout of one iteration, T labelled steps, with the H-1 frames of
history that preceded it. A frame with its labels is ~0.4 KB where a 1 s window would be ~9 KB, so windows are
rebuilt at sample time: the window of step t is frames[t : t + H], with every position before the start of
t's episode replaced by the episode's first frame -- exactly what the rollout's history showed the student
(`student.networks.push_frame`), and never a frame of the previous episode.

While D fits, it holds the exact union of D_1..D_k. Beyond capacity it keeps either a uniform sample of every
segment ever offered (reservoir sampling, Vitter's Algorithm R, one segment at a time so the result is exact)
or the newest segments (a ring).
"""

from __future__ import annotations

import flax.struct
import jax
import jax.numpy as jnp


@flax.struct.dataclass
class Segments:
    """A batch of segments [S, ...] from one rollout."""

    frames: jax.Array  # [S, H - 1 + T, P] raw proprio frames
    episode_step: jax.Array  # [S, T] steps since the episode began, for each labelled step
    action: jax.Array  # [S, T, A] teacher action labels
    latent: jax.Array  # [S, T, Z] teacher latent labels
    priority: jax.Array  # [S, T] ||a_student - a_teacher||^2 when collected (dagger.priority's sampling weights)


@flax.struct.dataclass
class Buffer:
    """Capacity C segments."""

    data: Segments  # [C, ...]
    size: jax.Array  # int32: filled slots
    seen: jax.Array  # int32: segments ever offered


def empty(capacity: int, history: int, steps: int, proprio: int, action: int, latent: int) -> Buffer:
    data = Segments(
        frames=jnp.zeros((capacity, history - 1 + steps, proprio), jnp.float32),
        episode_step=jnp.zeros((capacity, steps), jnp.int32),
        action=jnp.zeros((capacity, steps, action), jnp.float32),
        latent=jnp.zeros((capacity, steps, latent), jnp.float32),
        priority=jnp.zeros((capacity, steps), jnp.float32),
    )
    return Buffer(data=data, size=jnp.int32(0), seen=jnp.int32(0))


def from_rollout(
    prefix: jax.Array,
    frames: jax.Array,
    episode_step: jax.Array,
    action: jax.Array,
    latent: jax.Array,
    priority: jax.Array,
) -> Segments:
    """One rollout's segments from the history its envs started with (prefix [B, H, P]) and its time-major outputs
    [T, B, ...]: the frame each step observed (the last starts the next rollout, so it is left out), the steps
    since each episode began, the labels and the student's disagreement with them."""
    swap = lambda x: jnp.swapaxes(x, 0, 1)  # noqa: E731  [T, B, ...] -> [B, T, ...]
    return Segments(
        frames=jnp.concatenate([prefix, swap(frames[:-1])], axis=1),
        episode_step=swap(episode_step),
        action=swap(action),
        latent=swap(latent),
        priority=swap(priority),
    )


def capacity(buf: Buffer) -> int:
    return buf.data.frames.shape[0]


def add(buf: Buffer, new: Segments, key: jax.Array, reservoir: bool) -> Buffer:
    """Offer every segment of `new`, in order."""
    cap = capacity(buf)

    def offer(b: Buffer, x: tuple[Segments, jax.Array]) -> tuple[Buffer, None]:
        seg, k = x
        if reservoir:
            j = jax.random.randint(k, (), 0, jnp.maximum(b.seen + 1, 1))  # uniform in [0, seen]
            slot = jnp.where(b.seen < cap, b.seen, j)
            keep = (b.seen < cap) | (j < cap)
        else:
            slot, keep = b.seen % cap, jnp.bool_(True)
        slot = jnp.clip(slot, 0, cap - 1)
        # Rewrite the slot with itself when the segment is not kept: O(segment) per offer, in place.
        data = jax.tree.map(lambda store, s: store.at[slot].set(jnp.where(keep, s, store[slot])), b.data, seg)
        return Buffer(data=data, size=jnp.minimum(b.size + 1, cap), seen=b.seen + 1), None

    n = new.frames.shape[0]
    buf, _ = jax.lax.scan(offer, buf, (new, jax.random.split(key, n)))
    return buf


def windows(data: Segments, seg: jax.Array, t: jax.Array, history: int) -> jax.Array:
    """History windows [M, H, P] for (segment, step) pairs [M]; see the module docstring for the rule."""
    start = t + (history - 1) - data.episode_step[seg, t]  # position of the episode's first frame
    pos = t[:, None] + jnp.arange(history)[None]  # [M, H] positions in the segment's frame array
    pos = jnp.maximum(pos, start[:, None])
    return data.frames[seg[:, None], pos]


def sample(
    buf: Buffer, key: jax.Array, n: int, history: int, weights: Weights | None = None
) -> tuple[jax.Array, jax.Array, jax.Array]:
    """n (window, action label, latent label) triples over the filled frames of the buffer: uniform, or drawn in
    proportion to `weights` (priority_weights)."""
    k_seg, k_t = jax.random.split(key)
    steps = buf.data.action.shape[1]
    if weights is None:
        seg = jax.random.randint(k_seg, (n,), 0, jnp.maximum(buf.size, 1))
        t = jax.random.randint(k_t, (n,), 0, steps)
    else:  # a segment by its total weight (inverse CDF), then a step of it by the steps' weights
        u = jax.random.uniform(k_seg, (n,), maxval=weights.segment_cdf[-1])
        seg = jnp.clip(jnp.searchsorted(weights.segment_cdf, u, side="right"), 0, jnp.maximum(buf.size, 1) - 1)
        t = jax.random.categorical(k_t, jnp.log(weights.step[seg]), axis=-1)
    return windows(buf.data, seg, t, history), buf.data.action[seg, t], buf.data.latent[seg, t]


@flax.struct.dataclass
class Weights:
    """Sampling weights of a buffer's frames (priority_weights)."""

    step: jax.Array  # [C, T] each frame's weight, 0 beyond the filled segments
    segment_cdf: jax.Array  # [C] running sum of the segments' total weights


# Weight of a frame the student matched exactly, relative to the mean disagreement: it stays drawable.
PRIORITY_FLOOR = 1e-3


def priority_weights(buf: Buffer, alpha: float) -> Weights:
    """Frame f's weight (d_f + PRIORITY_FLOOR * mean d)^alpha, d = the student's squared action error when the frame
    was collected (prioritized replay's rule with the imitation loss as the error), over the filled segments. The
    segments' sums are normalized to mean 1 before the running sum, so float32 resolves a segment's share."""
    filled = jnp.arange(capacity(buf)) < buf.size
    d = buf.data.priority
    mean = jnp.sum(jnp.where(filled[:, None], d, 0.0)) / jnp.maximum(buf.size * d.shape[1], 1)
    w = jnp.where(filled[:, None], jnp.power(d + PRIORITY_FLOOR * mean + 1e-12, alpha), 0.0)
    seg = jnp.sum(w, axis=1)
    seg = seg / jnp.maximum(jnp.sum(seg) / jnp.maximum(buf.size, 1), 1e-30)
    return Weights(step=w, segment_cdf=jnp.cumsum(seg))


def effective_share(weights: Weights, size: jax.Array) -> jax.Array:
    """Kish's effective sample size of the weights over the filled frames, as a share of them: 1 = uniform."""
    w = weights.step
    return jnp.square(jnp.sum(w)) / jnp.maximum(jnp.sum(jnp.square(w)) * size * w.shape[1], 1e-30)


def nbytes(buf: Buffer) -> int:
    return sum(x.size * x.dtype.itemsize for x in jax.tree.leaves(buf.data))
