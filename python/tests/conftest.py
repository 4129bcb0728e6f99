"""Tests of the castaway Python package; run from the repository root
(`pytest python/tests`), where the scenarios and solvers are."""

import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(autouse=True)
def _at_root(monkeypatch):
    monkeypatch.chdir(ROOT)


@pytest.fixture
def castaway_bin():
    """The castaway binary (CASTAWAY_BIN, else target/release/castaway)."""
    b = Path(os.environ.get("CASTAWAY_BIN", ROOT / "target" / "release" / "castaway"))
    if not b.exists():
        pytest.skip(f"no castaway binary at {b} (cargo build --release)")
    return b
