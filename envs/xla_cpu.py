"""XLA:CPU compiler settings for the CPU side of the pipeline (tests, the demo, CPU evaluation).

On a CPU most of the time of a short MJX run is compiling: one env step is a ~30 s XLA:CPU compile on two
cores, and every distinct program that contains it (a rollout, a training iteration, a scoring scan) pays it
again. XLA:CPU's newer fusion emitters take 1.4-1.9x as long as its classic ones to compile this env's programs
and run them no faster (`benchmarks/cpu_compile.py`, numbers in benchmarks/RESULTS.md), so CPU runs use the
classic ones. The flag only changes how XLA:CPU generates code; GPU programs are untouched.
"""

from __future__ import annotations

import importlib.metadata
import os

FLAG = "--xla_cpu_use_fusion_emitters=false"
# XLA aborts the process on a flag it does not know, so the flag is set only for jaxlib versions where it was
# seen to exist: 0.10.2, this project's CPU machines and CI. jaxlib 0.11.2 (the GPU image) no longer has it:
# `XLA_FLAGS=--xla_cpu_use_fusion_emitters=false python -c "import jax; jax.devices()"` aborts there with
# "Unknown flag in XLA_FLAGS" (checked 2026-12-17), so that XLA always uses its new emitters. Elsewhere nothing
# changes.
KNOWN_JAXLIB = ("0.10.",)


def use_classic_cpu_emitters() -> bool:
    """Add FLAG to XLA_FLAGS unless the user set the option or the jaxlib is untested; True if it is in effect.

    Call before JAX's first computation: XLA reads XLA_FLAGS once, when its first backend starts.
    """
    flags = os.environ.get("XLA_FLAGS", "")
    if "xla_cpu_use_fusion_emitters" in flags:  # the user's own choice wins
        return FLAG in flags.split()
    try:
        version = importlib.metadata.version("jaxlib")
    except importlib.metadata.PackageNotFoundError:
        return False
    if not version.startswith(KNOWN_JAXLIB):
        return False
    os.environ["XLA_FLAGS"] = f"{flags} {FLAG}".strip()
    return True
