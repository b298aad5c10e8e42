"""Silences the notice `mujoco.mjx` prints at its first import without the warp-lang wheel.

Without warp-lang (not a dependency: this project runs MJX's JAX implementation) `mujoco.mjx`, and brax, which
imports it, print "Failed to import warp" / "mujoco_warp" on stdout when `mujoco.mjx.warp` first runs. The envs
package used to import mjx itself, silenced, so that every later import found it done; that cost every process
that imports envs most of a second, the CPU evaluation's included, which never uses mjx. Instead this module,
imported by envs/__init__.py (every module of the project that reaches MuJoCo imports the envs package first),
puts a finder on `sys.meta_path` that runs `mujoco.mjx.warp`, whenever and by whomever it is first imported, with
stdout silenced. Nothing else of the import changes: the module is found, created and cached as usual.
"""

from __future__ import annotations

import contextlib
import importlib.abc
import io
import sys
from importlib.machinery import ModuleSpec, PathFinder
from types import ModuleType
from typing import Any

NOISY = "mujoco.mjx.warp"


class _SilencedLoader(importlib.abc.Loader):
    """Runs the wrapped loader's module with stdout silenced; everything else is the wrapped loader's."""

    def __init__(self, loader: Any) -> None:
        self.loader = loader

    def create_module(self, spec: ModuleSpec) -> ModuleType | None:
        return self.loader.create_module(spec)

    def exec_module(self, module: ModuleType) -> None:
        with contextlib.redirect_stdout(io.StringIO()):
            self.loader.exec_module(module)

    def __getattr__(self, name: str) -> Any:  # get_source, get_resource_reader, ...: the wrapped loader's
        return getattr(self.loader, name)


class _SilenceWarpNotice(importlib.abc.MetaPathFinder):
    """Finds `mujoco.mjx.warp` as the import system would, and hands it a silenced loader."""

    def find_spec(self, name: str, path: Any, target: ModuleType | None = None) -> ModuleSpec | None:
        if name != NOISY:
            return None
        spec = PathFinder.find_spec(name, path, target)
        if spec is not None and spec.loader is not None:
            spec.loader = _SilencedLoader(spec.loader)
        return spec


if NOISY not in sys.modules and not any(type(f).__name__ == _SilenceWarpNotice.__name__ for f in sys.meta_path):
    sys.meta_path.insert(0, _SilenceWarpNotice())
