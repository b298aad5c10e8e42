"""common.xla_cpu sets its XLA:CPU flag only where it is known to exist and never over a user's own choice."""

from __future__ import annotations

import importlib.metadata

import pytest

from common import xla_cpu


def test_adds_the_flag_for_a_known_jaxlib(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("XLA_FLAGS", "--xla_force_host_platform_device_count=2")
    monkeypatch.setattr(importlib.metadata, "version", lambda name: "0.10.2")
    assert xla_cpu.use_classic_cpu_emitters()
    assert xla_cpu.FLAG in xla_cpu.os.environ["XLA_FLAGS"].split()
    assert "--xla_force_host_platform_device_count=2" in xla_cpu.os.environ["XLA_FLAGS"]  # kept
    assert xla_cpu.use_classic_cpu_emitters()  # idempotent: set once
    assert xla_cpu.os.environ["XLA_FLAGS"].count("xla_cpu_use_fusion_emitters") == 1


def test_leaves_an_unknown_jaxlib_and_the_users_choice_alone(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("XLA_FLAGS", "")
    monkeypatch.setattr(importlib.metadata, "version", lambda name: "0.11.2")  # the GPU image: no such flag
    assert not xla_cpu.use_classic_cpu_emitters()  # it would abort the process: not set
    assert xla_cpu.os.environ["XLA_FLAGS"] == ""
    monkeypatch.setenv("XLA_FLAGS", "--xla_cpu_use_fusion_emitters=true")
    monkeypatch.setattr(importlib.metadata, "version", lambda name: "0.10.2")
    assert not xla_cpu.use_classic_cpu_emitters()
    assert xla_cpu.os.environ["XLA_FLAGS"] == "--xla_cpu_use_fusion_emitters=true"


def test_the_tests_flag_goes_beside_the_emitters_flag_and_yields_to_the_user(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("XLA_FLAGS", "")
    monkeypatch.setattr(importlib.metadata, "version", lambda name: "0.10.2")
    assert xla_cpu.use_classic_cpu_emitters() and xla_cpu.use_unoptimised_codegen()
    assert xla_cpu.os.environ["XLA_FLAGS"].split() == [xla_cpu.FLAG, xla_cpu.UNOPTIMISED]
    monkeypatch.setenv("XLA_FLAGS", "--xla_backend_optimization_level=3")
    assert not xla_cpu.use_unoptimised_codegen()
    assert xla_cpu.os.environ["XLA_FLAGS"] == "--xla_backend_optimization_level=3"
