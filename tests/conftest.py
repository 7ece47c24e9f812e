"""Shared fixtures. ``shared_data`` points at ../shared/data (real third-party files)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED_DATA = Path(os.environ.get("CMACF_SHARED_DATA", REPO.parent / "shared" / "data"))


def require_shared(path: Path) -> Path:
    """Skip (with a reason) where the shared files are absent, but fail under CI=true."""
    if path.exists():
        return path
    if os.environ.get("CI") == "true":
        pytest.fail(f"shared data missing under CI: {path}")
    pytest.skip(f"shared data not present: {path}")


@pytest.fixture(scope="session")
def shots_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Where browser tests save screenshots: a temporary folder, so that ``make test`` leaves the
    working tree clean; ``docs/img`` when ``CMACF_DOCS_SHOTS=1`` (``make docs-shots``)."""
    if os.environ.get("CMACF_DOCS_SHOTS") == "1":
        out = REPO / "docs" / "img"
        out.mkdir(parents=True, exist_ok=True)
        return out
    return tmp_path_factory.mktemp("shots")


@pytest.fixture(scope="session")
def shared_data() -> Path:
    return require_shared(SHARED_DATA)


@pytest.fixture(scope="session")
def jacquard_samples(shared_data: Path) -> Path:
    return require_shared(shared_data / "jacquard-samples")
