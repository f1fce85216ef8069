import os
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)  # tests/shapes.py
sys.path.insert(0, os.path.dirname(HERE))  # the repository (for a run without install)

import pytest  # noqa: E402

# Modules whose expensive module-scoped fixture (a FreeCAD run, the preview renders) must
# run once: under ``pytest -n 2 --dist loadgroup`` (the README's test command) all their
# tests go to one worker; every other test is distributed on its own.
_ONE_WORKER = {"test_freecad_workbench", "test_preview"}


def pytest_collection_modifyitems(config, items):
    for item in items:
        name = item.module.__name__.rsplit(".", 1)[-1]
        if name in _ONE_WORKER:
            item.add_marker(pytest.mark.xdist_group(name))
