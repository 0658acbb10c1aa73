"""``impactlab bench``: runs each benchmark script, passes --quick, prints its table."""

from __future__ import annotations

from pathlib import Path

from api import cli as _cli
from api.cli._cmd_bench import BENCHMARKS, default_benchmarks_dir

FAKE = """import sys
if "--help" in sys.argv:
    print("usage: [--quick]")
    sys.exit(0)
print("| case | quick |")
print("| {name} | %s |" % ("--quick" in sys.argv[1:]))
sys.exit({code})
"""


def _fake_benchmarks(tmp_path, codes=(0, 0)):
    directory = tmp_path / "benchmarks"
    directory.mkdir()
    for name, code in zip(BENCHMARKS, codes):
        (directory / name).write_text(FAKE.format(name=name, code=code))
    return directory


def test_runs_every_benchmark_with_quick(tmp_path, capsys):
    directory = _fake_benchmarks(tmp_path)
    assert _cli.main(["bench", "--quick", "--benchmarks-dir", str(directory)]) == 0
    out = capsys.readouterr().out
    for name in BENCHMARKS:
        assert f"== {name} (quick)" in out
        assert f"| {name} | True |" in out
        assert f"-- {name}: exit 0" in out


def test_only_selects_one(tmp_path, capsys):
    directory = _fake_benchmarks(tmp_path)
    assert _cli.main(["bench", "--only", "fitting", "--benchmarks-dir", str(directory)]) == 0
    out = capsys.readouterr().out
    assert "| bench_fitting.py | False |" in out
    assert "bench_velocimetry.py" not in out


def test_failing_benchmark_sets_the_exit_code(tmp_path, capsys):
    directory = _fake_benchmarks(tmp_path, codes=(0, 3))
    assert _cli.main(["bench", "--benchmarks-dir", str(directory)]) == 1
    assert "-- bench_fitting.py: exit 3" in capsys.readouterr().out


def test_missing_scripts_are_reported(tmp_path, capsys):
    assert _cli.main(["bench", "--benchmarks-dir", str(tmp_path)]) == 1
    err = capsys.readouterr().err
    assert "bench_velocimetry.py not found" in err


def test_default_directory_is_the_checkout(monkeypatch):
    checkout = Path(__file__).resolve().parents[3]
    monkeypatch.chdir(checkout)  # editable install: beside api/; installed: ./benchmarks
    assert default_benchmarks_dir() == checkout / "benchmarks"


def test_installed_copy_uses_the_current_directory(tmp_path, monkeypatch):
    from api.cli import _cmd_bench

    site = tmp_path / "site-packages" / "api"
    site.mkdir(parents=True)
    monkeypatch.setattr(_cmd_bench, "__file__", str(site / "_cmd_bench.py"))
    monkeypatch.chdir(tmp_path)
    assert default_benchmarks_dir() == site.parent / "benchmarks"  # nothing anywhere
    (tmp_path / "benchmarks").mkdir()
    assert default_benchmarks_dir() == tmp_path / "benchmarks"


def test_scripts_without_quick_get_smaller_sizes(tmp_path, capsys):
    directory = tmp_path / "benchmarks"
    directory.mkdir()
    (directory / "bench_velocimetry.py").write_text(
        "import sys\n"
        "if '--help' in sys.argv:\n"
        "    print('usage: [--pairs N] [--drift-frames N]')\n"
        "    sys.exit(0)\n"
        "print('args', sys.argv[1:])\n")
    assert _cli.main(["bench", "--quick", "--only", "velocimetry",
                      "--benchmarks-dir", str(directory)]) == 0
    assert "args ['--pairs', '200', '--drift-frames', '2000']" in capsys.readouterr().out


def test_json_lists_every_run(tmp_path, capsys):
    import json

    directory = _fake_benchmarks(tmp_path, codes=(0, 3))
    assert _cli.main(["bench", "--json", "--benchmarks-dir", str(directory)]) == 1
    out = json.loads(capsys.readouterr().out)
    assert [(b["name"], b["exit_code"]) for b in out["benchmarks"]] == [
        (BENCHMARKS[0], 0), (BENCHMARKS[1], 3)]
    assert out["benchmarks"][1]["output"] == f"| case | quick |\n| {BENCHMARKS[1]} | False |"
