"""One step of an exported policy on one CPU thread, batch 1: onnxruntime on `train.py export`'s ONNX (torch's
exporter), the .npz through evaluation/exported.py's NumPy forward pass, and, where the package is installed,
jax2onnx's conversion of the same JAX function (the other converter considered). Prints p50/p99 [us] and the
largest action difference from the JAX policy on random raw inputs.

Usage: python benchmarks/export_latency.py [--policy checkpoints/student] [--steps 5000]
"""

from __future__ import annotations

import argparse
import functools
import json
import os
import pathlib
import sys
import tempfile
import time

os.environ.setdefault("JAX_PLATFORMS", "cpu")
sys.path[:0] = [str(pathlib.Path(__file__).parents[1])]  # the repo root (no install needed)

import numpy as np  # noqa: E402


def percentiles(fn, x: np.ndarray, steps: int) -> dict[str, float]:
    for _ in range(200):  # warm-up
        fn(x)
    times = np.empty(steps)
    for i in range(steps):
        t = time.perf_counter()
        fn(x)
        times[i] = time.perf_counter() - t
    return {"p50_us": float(np.percentile(times, 50) * 1e6), "p99_us": float(np.percentile(times, 99) * 1e6)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--policy", default="checkpoints/student")
    parser.add_argument("--steps", type=int, default=5000)
    args = parser.parse_args()

    import jax
    import jax.numpy as jnp
    import onnxruntime as ort

    from evaluation.exported import ExportedPolicy
    from pipeline.export import export, weights

    kind, arrays, contract = weights(args.policy)
    ours = contract  # the env the policy was trained in is the one it is run in
    if kind == "teacher":
        from teacher.checkpoint import load_teacher

        t = load_teacher(args.policy)
        shape, fn = (sum(s["size"] for s in contract["observation"]["privileged"]),), lambda x: t.policy(x)
    else:
        from student.checkpoint import load_student

        s = load_student(args.policy)
        frames, size = contract["history"]["frames"], sum(x["size"] for x in contract["observation"]["proprio"])
        shape, fn = (frames, size), lambda x: s.apply(s.params, x)[0]
    rng = np.random.default_rng(0)
    probe = rng.normal(0.0, 1.5, (64, *shape)).astype(np.float32)
    want = np.asarray(jax.jit(fn)(jnp.asarray(probe)))
    one = probe[:1]
    rows = {}
    with tempfile.TemporaryDirectory() as d:
        for suffix in (".onnx", ".npz"):
            t0 = time.perf_counter()
            policy = ExportedPolicy(export(args.policy, pathlib.Path(d) / f"policy{suffix}"), ours)
            step = functools.partial(policy.act, first=None)
            row = {"convert_s": time.perf_counter() - t0, **percentiles(step, one, args.steps)}
            row["max_abs_diff"] = float(np.abs(policy.act(probe, None) - want).max())
            rows[f"train.py export {suffix}"] = row
        try:
            from jax2onnx import to_onnx
        except ImportError:
            to_onnx = None
        if to_onnx is not None:
            t0 = time.perf_counter()
            model = to_onnx(fn, [("B", *shape)], model_name="policy")
            convert_s = time.perf_counter() - t0
            options = ort.SessionOptions()
            options.intra_op_num_threads = options.inter_op_num_threads = 1
            runtime = ort.InferenceSession(model.SerializeToString(), options, providers=["CPUExecutionProvider"])
            name = runtime.get_inputs()[0].name
            run = lambda x: runtime.run(None, {name: x})[0]  # noqa: E731
            rows["jax2onnx"] = {"convert_s": convert_s, **percentiles(run, one, args.steps)}
            rows["jax2onnx"]["max_abs_diff"] = float(np.abs(run(probe) - want).max())
    print(json.dumps({"policy": args.policy, "kind": kind, "rows": rows}, indent=1))


if __name__ == "__main__":
    main()
