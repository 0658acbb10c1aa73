"""The docstring examples of every module run and check their answers.

``fitting``'s examples are run, module by module and with a list of the
modules that must keep theirs, by ``tests/fitting/test_docstrings.py``; this
file runs those of the other packages, the rooms of ``api`` included.
"""

from __future__ import annotations

import doctest
import importlib
import pkgutil

import pytest

import acquisition
import api
import velocimetry

PACKAGES = (acquisition, velocimetry, api)


def _modules(package) -> list[str]:
    return sorted(info.name for info in pkgutil.walk_packages(package.__path__,
                                                             prefix=f"{package.__name__}.")
                  if not info.name.endswith("__main__"))


MODULES = [name for package in PACKAGES for name in _modules(package)]


@pytest.mark.parametrize("name", MODULES)
def test_examples(name):
    module = importlib.import_module(name)
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert result.failed == 0


@pytest.mark.parametrize("package", PACKAGES[:2], ids=lambda p: p.__name__)
def test_scientific_packages_keep_examples(package):
    attempted = sum(doctest.testmod(importlib.import_module(name), optionflags=doctest.ELLIPSIS,
                                    report=False).attempted
                    for name in _modules(package))
    assert attempted >= 5
