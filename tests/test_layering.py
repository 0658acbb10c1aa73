"""The import arrows of docs/architecture.md, checked by parsing every module with ``ast``.

    api -> acquisition, velocimetry, fitting;  acquisition -> fitting;
    velocimetry and fitting import no project package.

Inside ``api`` the rooms have one-way arrows too (docs/architecture.md)::

    core <- store <- pipeline <- jobs <- campaign <- http <- cli

a room may import the rooms to its left (and ``api.web``, the browser pages,
sits beside ``http``); FastAPI and pydantic only in ``http``, ``web`` and
``core`` (settings), argparse only in ``cli``.

Third-party rules: fitting and velocimetry stay pure (no h5py,
fastapi, pydantic, starlette, uvicorn; fitting also no cv2); h5py only in
acquisition and api; HTTP only in api.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGES = ("fitting", "velocimetry", "acquisition", "api")

ALLOWED = {
    "fitting": set(),
    "velocimetry": set(),
    "acquisition": {"fitting"},
    "api": {"acquisition", "velocimetry", "fitting"},
}

HTTP = {"fastapi", "starlette", "uvicorn", "httpx", "pydantic", "pydantic_settings"}
FORBIDDEN_THIRD_PARTY = {
    "fitting": {"cv2", "h5py", "tifffile", "matplotlib", "sqlite3"} | HTTP,
    "velocimetry": {"h5py", "tifffile", "matplotlib", "sqlite3"} | HTTP,
    "acquisition": {"sqlite3"} | HTTP,
    "api": set(),
}

API_ROOMS = ("core", "store", "pipeline", "jobs", "campaign", "http", "web", "cli")
API_ALLOWED = {
    "core": set(),
    "store": {"core"},
    "pipeline": {"core", "store"},
    "jobs": {"core", "store", "pipeline"},
    "campaign": {"core", "store", "pipeline", "jobs"},
    "http": {"core", "store", "pipeline", "jobs", "campaign"},
    "web": {"core", "store", "pipeline", "jobs", "campaign", "http"},
    "cli": {"core", "store", "pipeline", "jobs", "campaign", "http", "web"},
}
API_FORBIDDEN_THIRD_PARTY = {
    "core": {"fastapi", "starlette", "argparse"},
    "store": HTTP | {"argparse"},
    "pipeline": HTTP | {"argparse"},
    "jobs": HTTP | {"argparse"},
    "campaign": HTTP | {"argparse"},
    "http": {"argparse"},
    "web": {"argparse"},
    "cli": set(),
}

ROOT = Path(__file__).resolve().parents[1]


def _api_rooms_imported(tree: ast.AST, module_parts: list[str]) -> set[str]:
    """The rooms of ``api`` (``api.<room>``) that a module of api imports."""
    rooms = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            modules = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = module_parts[: len(module_parts) - node.level]
                modules = [".".join([*base, *(node.module or "").split(".")]).rstrip(".")]
                if not node.module:
                    modules = [".".join([*base, alias.name]) for alias in node.names]
            else:
                modules = [node.module or ""]
                if node.module == "api":
                    modules = [f"api.{alias.name}" for alias in node.names]
        else:
            continue
        for module in modules:
            parts = module.split(".")
            if len(parts) >= 2 and parts[0] == "api":
                rooms.add(parts[1])
    return rooms


def api_room_violations(root: Path) -> list[str]:
    """Imports between the rooms of ``api`` against :data:`API_ALLOWED`."""
    violations = []
    api_dir = root / "api"
    if not api_dir.is_dir():
        return violations
    for path in sorted(api_dir.rglob("*.py")):
        rel = path.relative_to(root)
        parts = list(rel.with_suffix("").parts)
        if len(parts) < 3:  # api/__init__.py, api/__main__.py: the front door
            continue
        room = parts[1]
        if room not in API_ALLOWED:
            violations.append(f"{rel}: api/{room} is not a room of api (add it to the arrows)")
            continue
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        for other in sorted(_api_rooms_imported(tree, parts) - {room}):
            if other not in API_ALLOWED[room]:
                violations.append(f"{rel}: api.{room} must not import api.{other}")
        for name in sorted(_imported_top_names(tree, "api", parts)):
            if name in API_FORBIDDEN_THIRD_PARTY[room]:
                violations.append(f"{rel}: api.{room} must not use {name}")
    return violations


def _imported_top_names(tree: ast.AST, package: str, module_parts: list[str]) -> set[str]:
    """Top-level names imported by a module, relative imports resolved."""
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                names.add(alias.name.split(".")[0])
        elif isinstance(node, ast.ImportFrom):
            if node.level == 0:
                names.add((node.module or "").split(".")[0])
            else:
                # from . import x / from ..pkg import y, resolved against the
                # module's own package path
                base = module_parts[: len(module_parts) - node.level]
                if not base:
                    # climbed above the package: the target is a sibling
                    target = (node.module or "").split(".")[0]
                    names.add(target or "<beyond-root>")
                else:
                    names.add(base[0])
    names.discard("")
    return names


def layering_violations(root: Path) -> list[str]:
    """Every forbidden import under ``root``, as readable strings."""
    violations = []
    for package in PACKAGES:
        package_dir = root / package
        if not package_dir.is_dir():
            continue
        for path in sorted(package_dir.rglob("*.py")):
            rel = path.relative_to(root)
            parts = list(rel.with_suffix("").parts)
            tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
            for name in sorted(_imported_top_names(tree, package, parts)):
                if name == package:
                    continue
                if name in PACKAGES and name not in ALLOWED[package]:
                    violations.append(f"{rel}: {package} must not import {name}")
                if name in FORBIDDEN_THIRD_PARTY[package]:
                    violations.append(f"{rel}: {package} must not use {name}")
    return violations


def test_tree_respects_design_arrows():
    assert layering_violations(ROOT) == []


def test_api_rooms_respect_their_arrows():
    assert api_room_violations(ROOT) == []


def test_every_api_room_documents_itself():
    for room in API_ROOMS:
        init = ROOT / "api" / room / "__init__.py"
        if room == "web" and not init.exists():
            continue
        doc = ast.get_docstring(ast.parse(init.read_text(encoding="utf-8")))
        assert doc and "import" in doc, f"api/{room}/__init__.py must say what it may import"


@pytest.mark.parametrize(
    ("rel", "source", "expected"),
    [
        ("api/store/_x.py", "from api.http import create_app\n", "api.store must not import api.http"),
        ("api/core/_x.py", "from api.store import TrialStore\n", "api.core must not import api.store"),
        ("api/pipeline/_x.py", "from ..jobs import JobRunner\n", "api.pipeline must not import api.jobs"),
        ("api/jobs/_x.py", "from api import cli\n", "api.jobs must not import api.cli"),
        ("api/campaign/_x.py", "import api.http._app\n", "api.campaign must not import api.http"),
        ("api/store/_x.py", "from fastapi import Depends\n", "api.store must not use fastapi"),
        ("api/pipeline/_x.py", "import argparse\n", "api.pipeline must not use argparse"),
        ("api/misc/_x.py", "import os\n", "api/misc is not a room"),
    ],
)
def test_synthetic_api_room_violation_is_caught(tmp_path, rel, source, expected):
    files = {f"{p}/__init__.py": "" for p in PACKAGES}
    files[rel] = source
    _write_tree(tmp_path, files)
    violations = api_room_violations(tmp_path)
    assert len(violations) == 1
    assert expected in violations[0]


def test_synthetic_api_room_arrows_pass(tmp_path):
    files = {f"{p}/__init__.py": "" for p in PACKAGES}
    files["api/cli/_x.py"] = "from api.http import create_app\nfrom api.store import TrialStore\nimport argparse\n"
    files["api/http/routes/trials.py"] = "from .._deps import Store\nfrom api.pipeline import process_trial\nimport fastapi\n"
    files["api/store/_x.py"] = "from api.core import json_safe\nfrom ._y import z\nimport h5py\n"
    _write_tree(tmp_path, files)
    assert api_room_violations(tmp_path) == []


def test_all_packages_present():
    for package in PACKAGES:
        assert (ROOT / package / "__init__.py").is_file(), package


def _write_tree(root: Path, files: dict[str, str]) -> None:
    for rel, text in files.items():
        path = root / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text, encoding="utf-8")


@pytest.mark.parametrize(
    ("rel", "source", "expected"),
    [
        ("fitting/_law.py", "import velocimetry\n", "fitting must not import velocimetry"),
        ("fitting/_law.py", "from api import create_app\n", "fitting must not import api"),
        ("velocimetry/_piv.py", "from fitting import final_depth\n", "velocimetry must not import fitting"),
        ("acquisition/_cam.py", "import velocimetry.track\n", "acquisition must not import velocimetry"),
        ("acquisition/_cam.py", "from api.store._store import Store\n", "acquisition must not import api"),
        ("fitting/_law.py", "import cv2\n", "fitting must not use cv2"),
        ("fitting/sub/_x.py", "import h5py\n", "fitting must not use h5py"),
        ("velocimetry/_piv.py", "from fastapi import FastAPI\n", "velocimetry must not use fastapi"),
        ("acquisition/_cam.py", "def f():\n    import fastapi\n", "acquisition must not use fastapi"),
        ("fitting/_law.py", "from ..api import x\n", "fitting must not import api"),
    ],
)
def test_synthetic_violation_is_caught(tmp_path, rel, source, expected):
    files = {f"{p}/__init__.py": "" for p in PACKAGES}
    files[rel] = source
    _write_tree(tmp_path, files)
    violations = layering_violations(tmp_path)
    assert len(violations) == 1
    assert expected in violations[0]


def test_synthetic_allowed_arrows_pass(tmp_path):
    files = {f"{p}/__init__.py": "" for p in PACKAGES}
    files["api/_app.py"] = "import fitting\nfrom velocimetry import track\nfrom acquisition import open_camera\nimport h5py, fastapi\n"
    files["acquisition/_cam.py"] = "from fitting import impact_trajectory\nimport h5py, cv2\nfrom . import _other\n"
    files["velocimetry/_piv.py"] = "import numpy, scipy, cv2\nfrom ._x import y\n"
    files["fitting/_law.py"] = "import numpy as np\nfrom scipy.special import lambertw\nfrom . import _x\n"
    _write_tree(tmp_path, files)
    assert layering_violations(tmp_path) == []
