"""Shared builders for the workflow tests: a quick synthetic campaign store.

The campaign (``impactlab demo --quick``) is run once per test session (per
xdist worker) into the session's base temp directory; every test that uses
it gets its own copy, so no test sees another's changes.
"""

from __future__ import annotations

import contextlib
import io
import json
import shutil
from pathlib import Path

import pytest

from api import cli as _cli


def build_quick_campaign(base: Path) -> tuple[Path, dict]:
    """Run ``impactlab demo --quick --json`` into ``base/quick-demo`` once; (dir, its JSON)."""
    target = base / "quick-demo"
    done = base / "quick-demo.json"
    if not done.is_file():
        if target.exists():
            shutil.rmtree(target)
        out = io.StringIO()
        with contextlib.redirect_stdout(out):
            code = _cli.main(["demo", "--quick", "--json", "--no-progress", "--workers", "1",
                              "--data-dir", str(target)])
        assert code == 0, out.getvalue()
        done.write_text(out.getvalue(), encoding="utf-8")
    return target, json.loads(done.read_text(encoding="utf-8"))


@pytest.fixture
def quick_campaign(tmp_path_factory, tmp_path) -> tuple[Path, dict]:
    """A private copy of the quick demo store and the demo's JSON output."""
    source, output = build_quick_campaign(tmp_path_factory.getbasetemp())
    copy = tmp_path / "store"
    shutil.copytree(source, copy)
    return copy, output


def test_builder_reuses_the_finished_campaign(tmp_path_factory):
    first_dir, first = build_quick_campaign(tmp_path_factory.getbasetemp())
    stamp = (first_dir / "index.sqlite").stat().st_mtime_ns
    second_dir, second = build_quick_campaign(tmp_path_factory.getbasetemp())
    assert second_dir == first_dir and second == first
    assert (first_dir / "index.sqlite").stat().st_mtime_ns == stamp
