"""The golden reference stages (``stages/``): rebuilt from the same synth scan and diffed layer by layer with
``usdanim diff``. A change of output fails here with the diff; if the change is meant, ``make golden`` writes the
new stages and the pull request shows the change in ``stages/`` (see the README, "Reviewing a change")."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from golden_stages import NAME, ROOT, portable_env

from usdanim.cli import main

GOLDEN = ROOT / "stages" / NAME


def _diff(capsys, a: Path, b: Path) -> tuple[int, str]:
    code = main(["diff", str(a), str(b)])
    return code, capsys.readouterr().out


def test_golden_stages_are_small_enough_for_git():
    if not GOLDEN.exists():
        pytest.fail(f"{GOLDEN} is missing: run make golden")
    size = sum(p.stat().st_size for p in GOLDEN.rglob("*") if p.is_file())
    assert size < 5 * 2**20


def test_a_rebuild_matches_the_golden_stages(tmp_path, capsys):
    """Rebuilt as ``make golden`` builds them: in a process of its own, in ``portable_env`` (numpy reads it at
    import), so that an AVX-512 machine rebuilds what an AVX2 one made."""
    run = subprocess.run([sys.executable, str(ROOT / "tests" / "golden_stages.py"), str(tmp_path)],
                         capture_output=True, text=True, env=portable_env(dict(os.environ)))  # fmt: skip
    assert run.returncode == 0, run.stderr[-2000:]
    made = tmp_path / NAME
    for root in ("scene.usda", "shots/demo.usda"):
        code, out = _diff(capsys, GOLDEN / root, made / root)
        lines = out.splitlines()
        shown = "\n".join(lines[:80]) + (f"\n... {len(lines) - 80} more lines" if len(lines) > 80 else "")
        assert code == 0, f"the output changed (make golden writes the new stages if that is meant):\n{shown}"
    assert (GOLDEN / "shots" / "demo.strokes.json").read_bytes() == (made / "shots" / "demo.strokes.json").read_bytes()
