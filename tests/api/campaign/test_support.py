"""The quick-campaign builder that the workflow tests share (tests/api/support.py)."""

from __future__ import annotations

import pytest

from tests.api.support import build_quick_campaign


@pytest.mark.slow  # builds the quick campaign (~17 s), like every user of the fixture
def test_builder_reuses_the_finished_campaign(tmp_path_factory):
    first_dir, first = build_quick_campaign(tmp_path_factory.getbasetemp())
    stamp = (first_dir / "index.sqlite").stat().st_mtime_ns
    second_dir, second = build_quick_campaign(tmp_path_factory.getbasetemp())
    assert second_dir == first_dir and second == first
    assert (first_dir / "index.sqlite").stat().st_mtime_ns == stamp
