"""Shared fixtures: every test gets its own cache root (never the user's ~/.cache/splatbridge)."""

import os
import sys
from pathlib import Path

import pytest

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")  # as the CLI does: torch's idle workers do not spin (before torch loads)
ROOT = Path(__file__).resolve().parents[1]


def pytest_configure(config):
    """Tests call node functions directly, outside the runner: give torch the runner's thread count once,
    on the main thread (importing splatbridge.nodes no longer sets it for the process)."""
    import torch

    from splatbridge.runner import torch_threads

    torch.set_num_threads(torch_threads())
ENGINE_TESTS = Path(__file__).parent / "engine"


@pytest.fixture(autouse=True)
def _isolated_cache(tmp_path_factory, monkeypatch):
    monkeypatch.setenv("SPLATBRIDGE_CACHE", str(tmp_path_factory.mktemp("sbcache")))


@pytest.fixture
def chain_registry(monkeypatch):
    """A registry with the built-ins plus the cheap test ops of tests/engine/chain_nodes.py."""
    from splatbridge.registry import discover

    monkeypatch.syspath_prepend(str(ENGINE_TESTS))
    monkeypatch.setenv("SPLATBRIDGE_PLUGINS", "chain_nodes")
    return discover()

