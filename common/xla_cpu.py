"""XLA:CPU compiler settings for the CPU side of the pipeline (tests, the demo, CPU evaluation).

On a CPU most of the time of a short MJX run is compiling: one env step is a ~30 s XLA:CPU compile on two
cores, and every distinct program that contains it (a rollout, a training iteration, a scoring scan) pays it
again. XLA:CPU's newer fusion emitters take 1.4-1.9x as long as its classic ones to compile this env's programs
and run them no faster (`benchmarks/cpu_compile.py`, numbers in benchmarks/RESULTS.md), so CPU runs use the
classic ones. The flag only changes how XLA:CPU generates code; GPU programs are untouched. The test suite
also compiles without LLVM's optimisations (UNOPTIMISED), which pays off only for programs run briefly.
"""

from __future__ import annotations

import importlib.metadata
import os

FLAG = "--xla_cpu_use_fusion_emitters=false"
# XLA aborts the process on a flag it does not know, so the flags are set only for jaxlib versions where they were
# seen to exist: 0.10.2, this project's CPU machines and CI. jaxlib 0.11.2 (the GPU image) no longer has it:
# `XLA_FLAGS=--xla_cpu_use_fusion_emitters=false python -c "import jax; jax.devices()"` aborts there with
# "Unknown flag in XLA_FLAGS" (checked 2026-12-17), so that XLA always uses its new emitters. Elsewhere nothing
# changes.
KNOWN_JAXLIB = ("0.10.",)

# LLVM's optimisation level 0 for XLA's code generation: an MJX step compiles in half the time and runs ~3x slower
# (benchmarks/cpu_compile.py: smoke env, 4 envs, 10.5 s instead of 21.0 s, 17.8 instead of 5.8 ms per step; a
# training program of convolutions runs ~6x slower). The test suite compiles many distinct programs and runs each
# for a few hundred steps, so it gains (clean-clone CI 9:30 instead of 13:18, benchmarks/RESULTS.md); the demo runs
# its DAgger iterations and the policies of its evaluation long enough to lose (7:07 against 4:12), so only the
# tests use it.
UNOPTIMISED = "--xla_backend_optimization_level=0"


def use_classic_cpu_emitters() -> bool:
    """Add FLAG to XLA_FLAGS unless the user set the option or the jaxlib is untested; True if it is in effect.

    Call before JAX's first computation: XLA reads XLA_FLAGS once, when its first backend starts.
    """
    return _add(FLAG)


def use_unoptimised_codegen() -> bool:
    """Add UNOPTIMISED to XLA_FLAGS as use_classic_cpu_emitters adds FLAG: for the test suite only (see UNOPTIMISED)."""
    return _add(UNOPTIMISED)


def _add(flag: str) -> bool:
    """Add `flag` (`--name=value`) to XLA_FLAGS unless the user set `name` or the jaxlib is untested; True if
    it is in effect."""
    flags = os.environ.get("XLA_FLAGS", "")
    name = flag.split("=")[0].lstrip("-")
    if name in flags:  # the user's own choice wins
        return flag in flags.split()
    try:
        version = importlib.metadata.version("jaxlib")
    except importlib.metadata.PackageNotFoundError:
        return False
    if not version.startswith(KNOWN_JAXLIB):
        return False
    os.environ["XLA_FLAGS"] = f"{flags} {flag}".strip()
    return True
