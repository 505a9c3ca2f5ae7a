"""Shared fixtures: small synthetic scans made once per test session, and the path to ../shared/data."""

from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SHARED_DATA = ROOT.parent / "shared" / "data"


def shared_data(relative: str) -> Path:
    """Path under ../shared/data, or skip the test with the reason when it is absent."""
    path = SHARED_DATA / relative
    if not path.exists():
        pytest.skip(f"{path} is absent (real data lives in ../shared/data beside the repository)")
    return path


@pytest.fixture(scope="session")
def synth_scan(tmp_path_factory) -> Path:
    """A 40-frame synthetic scan of room seed 3."""
    from usdanim.synth.generate import SynthOptions, synthesize

    out = tmp_path_factory.mktemp("scan_seed3")
    synthesize(out, SynthOptions(seed=3, frames=40))
    return out
