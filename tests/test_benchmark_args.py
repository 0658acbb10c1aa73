"""The benchmark scripts refuse bad arguments with the argument and its rule (not a wrong table)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"


def _load(name):
    spec = importlib.util.spec_from_file_location(name, BENCHMARKS / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_negative_openpiv_pairs_is_refused(capsys):
    bench = _load("bench_velocimetry")
    with pytest.raises(SystemExit) as exit_info:
        bench.main(["--openpiv-pairs", "-1", "--quick"])
    assert exit_info.value.code == 2
    assert "--openpiv-pairs must be >= 0" in capsys.readouterr().err


@pytest.mark.slow
def test_zero_openpiv_pairs_leaves_openpiv_out(tmp_path, capsys):
    bench = _load("bench_velocimetry")
    assert bench.main(["--scenes", "pp-20cm", "--frames", "120", "--presets", "fast",
                       "--openpiv-pairs", "0", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "no OpenPIV" in out
    rows = [line.split()[1] for line in out.splitlines() if line.startswith("pp-20cm")]
    assert rows == ["fast", "fft-xcorr"]
    assert (tmp_path / "frontier.png").stat().st_size > 0
