"""Shared fixtures. The Prefect settings below keep any flow test offline and its database in
the project (the Makefile sets the same for `make run`)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
SHARED_MESHES = ROOT.parent / "shared" / "meshes"

os.environ.setdefault("PREFECT_HOME", str(ROOT / ".prefect"))
os.environ.setdefault("PREFECT_SERVER_ANALYTICS_ENABLED", "false")
os.environ.setdefault("DO_NOT_TRACK", "1")
os.environ.setdefault("PREFECT_SERVER_EPHEMERAL_STARTUP_TIMEOUT_SECONDS", "120")


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)


def shared_meshes_available() -> bool:
    return (SHARED_MESHES / "catalog.csv").is_file()


needs_shared_meshes = pytest.mark.skipif(
    not shared_meshes_available() and not os.environ.get("CI"),
    reason="../shared/meshes is not beside this checkout",
)
