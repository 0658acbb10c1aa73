"""``impactlab bench``: run the velocimetry and fitting benchmarks, print their tables.

Each benchmark is a script in the repository's ``benchmarks/`` directory run
in a subprocess (so a slow or failing one cannot take the command down);
``--quick`` asks each for a short run (its own ``--quick``, or smaller sizes
for a script without one).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

HELP = "Run the velocimetry and fitting benchmarks and print their speed/accuracy tables."

BENCHMARKS = ("bench_velocimetry.py", "bench_fitting.py")


def default_benchmarks_dir() -> Path:
    """``benchmarks/`` next to the ``api`` package (a source checkout), else in the
    current directory (an installed copy run from the checkout's root)."""
    beside = Path(__file__).resolve().parents[1] / "benchmarks"
    here = Path.cwd() / "benchmarks"
    return beside if beside.is_dir() or not here.is_dir() else here


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--quick", action="store_true", help="short runs (passed to each script)")
    parser.add_argument("--only", choices=[name.removesuffix(".py").removeprefix("bench_")
                                           for name in BENCHMARKS],
                        action="append", default=[], help="only this benchmark (repeatable)")
    parser.add_argument("--benchmarks-dir", type=Path, default=None,
                        help="directory of the benchmark scripts (default: the checkout's benchmarks/)")
    parser.add_argument("--json", action="store_true",
                        help='print JSON: {"benchmarks": [{"name", "exit_code", "seconds", "output"}]}')


# Short-run options for scripts that have no --quick flag (option -> value).
SHORT_RUN_OPTIONS = {"--pairs": "200", "--drift-frames": "2000", "--openpiv-pairs": "50"}


def quick_arguments(script: Path) -> list[str]:
    """``--quick`` if the script offers it (per its ``--help``), else its known size options."""
    result = subprocess.run([sys.executable, str(script), "--help"], capture_output=True,
                            text=True, cwd=script.parent.parent, check=False)
    if "--quick" in result.stdout:
        return ["--quick"]
    args = []
    for option, value in SHORT_RUN_OPTIONS.items():
        if option in result.stdout:
            args += [option, value]
    return args


def run_benchmark(script: Path, *, quick: bool) -> tuple[int, str, float]:
    """Run one benchmark script; return (exit code, its stdout+stderr, seconds)."""
    command = [sys.executable, str(script)] + (quick_arguments(script) if quick else [])
    start = time.monotonic()
    # in the caller's directory, so that files a benchmark writes land there
    result = subprocess.run(command, capture_output=True, text=True, check=False)
    output = result.stdout + (f"\n[stderr]\n{result.stderr}" if result.returncode and result.stderr else "")
    return result.returncode, output, time.monotonic() - start


def run(args: argparse.Namespace) -> int:
    directory = args.benchmarks_dir or default_benchmarks_dir()
    names = [n for n in BENCHMARKS
             if not args.only or n.removesuffix(".py").removeprefix("bench_") in args.only]
    status, runs = 0, []
    for name in names:
        script = directory / name
        if not args.json:
            print(f"== {name}{' (quick)' if args.quick else ''}")
        if not script.is_file():
            message = f"{script} not found (benchmarks ship with the source checkout)"
            if args.json:
                runs.append({"name": name, "exit_code": None, "seconds": None, "output": "",
                             "error": message})
            else:
                print(f"impactlab bench: error: {message}", file=sys.stderr)
            status = 1
            continue
        code, output, seconds = run_benchmark(script, quick=args.quick)
        if args.json:
            runs.append({"name": name, "exit_code": code, "seconds": round(seconds, 3),
                         "output": output.rstrip()})
        else:
            print(output.rstrip())
            print(f"-- {name}: exit {code}, {seconds:.1f} s\n")
        status = status or (1 if code else 0)
    if args.json:
        print(json.dumps({"benchmarks": runs, "quick": bool(args.quick)}, indent=2))
    sys.stdout.flush()
    return status
