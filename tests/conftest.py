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

# Under pytest-xdist the workers share the 2 cores: one BLAS/OpenMP thread each, or the
# threads oversubscribe them (measured: the real-mesh tests ran 2-5x slower).
if os.environ.get("PYTEST_XDIST_WORKER"):
    for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(_var, "1")
    try:
        from threadpoolctl import threadpool_limits

        threadpool_limits(1)
    except ImportError:  # pragma: no cover - threadpoolctl comes with scikit/scipy stacks
        pass
