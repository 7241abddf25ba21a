"""Shared fixtures: the tests run offline against ``../shared/agent-zoo``."""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))
from reference_scenes import AGENT_ZOO

REPO = Path(__file__).resolve().parents[1]


def group_alive_after(group: int, seconds: float) -> bool:
    """Whether a process of the process group ``group`` is still there after ``seconds`` (an
    ended child waits a moment to be reaped)."""
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        try:
            os.killpg(group, 0)
        except ProcessLookupError:
            return False
        time.sleep(0.2)
    return True


@pytest.fixture(scope="session")
def zoo_root() -> Path:
    assert AGENT_ZOO.is_dir(), f"the agent zoo is expected at {AGENT_ZOO}"
    return AGENT_ZOO


@pytest.fixture(scope="session")
def zoo(zoo_root) -> dict:
    return {"root": str(zoo_root)}


@pytest.fixture(autouse=True)
def _offline(monkeypatch, tmp_path):
    """No test may download: an empty cache and no default zoo root from the environment."""
    monkeypatch.setenv("TORCHRL_ADV_ZOO_CACHE", str(tmp_path / "zoo-cache"))
    monkeypatch.delenv("TORCHRL_ADV_ZOO_ROOT", raising=False)
    monkeypatch.setenv("WANDB_SILENT", "true")
    os.environ.setdefault("MUJOCO_GL", "egl")
