"""The README's walkthroughs run as written: every ```bash block of its "Commands" and
"HTTP API" sections, in a scratch directory, each bounded in time.

The HTTP walkthrough starts its own server (``impactlab serve --port $PORT &``);
the test hands it a free port. Blocks run with ``bash -euo pipefail``, so a
failing step fails the test with the step's output.
"""

from __future__ import annotations

import os
import re
import socket
import subprocess
import sys
from pathlib import Path
from xml.etree import ElementTree

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
SECTIONS = ("Commands", "HTTP API")
TIME_LIMIT_S = 900  # each block; measured 90 s and 35 s on 2 busy cores


def section(name: str) -> str:
    text = README.read_text(encoding="utf-8")
    start = text.index(f"\n## {name}\n")
    end = text.find("\n## ", start + 1)
    return text[start:end if end > 0 else None]


def bash_blocks(name: str) -> list[str]:
    return re.findall(r"```bash\n(.*?)```", section(name), re.S)


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


BLOCKS = [(name, index, block) for name in SECTIONS
          for index, block in enumerate(bash_blocks(name))]


def test_the_sections_have_walkthroughs():
    assert [(name, index) for name, index, _ in BLOCKS] == [("Commands", 0), ("HTTP API", 0)]


@pytest.mark.slow  # end to end: the demo, a server, every command (about a minute)
@pytest.mark.parametrize(("name", "index", "block"), BLOCKS,
                         ids=[f"{name}-{index}" for name, index, _ in BLOCKS])
def test_readme_block_runs(name, index, block, tmp_path):
    (tmp_path / "sample_frames").symlink_to(ROOT / "sample_frames")
    env = {key: value for key, value in os.environ.items()
           if not key.startswith("IMPACTLAB_")}
    bindir = str(Path(sys.executable).parent)  # impactlab and python3 of this environment
    env.update(PATH=bindir + os.pathsep + env.get("PATH", ""), PORT=str(free_port()),
               PYTHONWARNINGS="ignore")
    script = "set -euo pipefail\n" + block
    result = subprocess.run(["bash", "-c", script], cwd=tmp_path, env=env, capture_output=True,
                            text=True, timeout=TIME_LIMIT_S, check=False)
    assert result.returncode == 0, (
        f"README {name} block {index} failed ({result.returncode}):\n{result.stdout[-4000:]}\n"
        f"{result.stderr[-4000:]}")
    if name == "Commands":
        for path in ("drop.png", "trial.png", "all-fits.csv", "export/track-1.csv",
                     "figs/fig1_speed_vs_depth.png"):
            assert (tmp_path / path).is_file(), path
        assert (tmp_path / "figs/fig2_depth_vs_density.pdf").read_bytes()[:5] == b"%PDF-"
        # the edited trial's fit is stale: the figures say they left it out
        assert "1 trials drawn; left out: 1 stale; 1 synthetic (not measurements)" in result.stdout
        assert "joint: k = " in result.stdout and "warning (synthetic_source)" in result.stdout
    else:
        assert (tmp_path / "fig1.png").read_bytes()[:4] == b"\x89PNG"
        svg = ElementTree.fromstring((tmp_path / "fig2.svg").read_bytes())
        assert svg.tag == "{http://www.w3.org/2000/svg}svg"
        # the last lines: frames uploaded; k, d1, verdict; failed fits; metadata version; depth
        frames, fit, failed, meta_version, depth = result.stdout.strip().splitlines()[-5:]
        k, d1, status = fit.split()
        assert int(frames) > 1000 and status == "warning"  # synthetic source
        assert abs(float(k) - 6.106e4) < 0.02 * 6.106e4 and abs(float(d1) - 8.083) < 0.2
        assert (failed, meta_version) == ("0", "2")
        assert abs(float(depth) - 5.289) < 0.01  # the scaling-law prediction [cm]
