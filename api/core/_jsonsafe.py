"""The JSON rule of the application layer: ``fitting.json_safe``, the project's one.

NaN and +-inf become null, numpy becomes Python, dataclasses and results
become dicts. It lives in ``fitting`` (the bottom layer that ``acquisition``
and ``api`` both import) so that every layer applies the same rule;
``velocimetry``, which imports no project package, keeps a private copy that
``tests/test_json_rule.py`` holds to the same answers.
"""

from fitting import json_safe

__all__ = ["json_safe"]
