"""The numpydoc Examples of every fitting module run and check their answers."""

from __future__ import annotations

import doctest
import importlib
import pkgutil

import pytest

import fitting

MODULES = sorted(info.name for info in pkgutil.iter_modules(fitting.__path__))
WITH_EXAMPLES = {"_depth", "_trajectory", "_materials", "_impact", "_fit", "_scaling", "_shallow",
                 "_scatter", "_track_noise"}


@pytest.mark.parametrize("name", MODULES)
def test_examples(name):
    module = importlib.import_module(f"fitting.{name}")
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS)
    assert result.failed == 0
    if name in WITH_EXAMPLES:  # the public functions' modules must keep their examples
        assert result.attempted > 0
