"""The numpydoc Examples of the fitting modules run and check their answers."""

from __future__ import annotations

import doctest
import importlib

import pytest

MODULES = ["_depth", "_trajectory", "_materials", "_impact", "_fit", "_scaling"]


@pytest.mark.parametrize("name", MODULES)
def test_examples(name):
    module = importlib.import_module(f"fitting.{name}")
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS)
    assert result.attempted > 0 and result.failed == 0
