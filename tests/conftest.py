import os
import shutil

import pytest


def pytest_collection_modifyitems(config, items):
    """LIGGGHTS tests run wherever the engine is installed; in CI a missing engine is a failure, not a skip."""
    if shutil.which("liggghts"):
        return
    if os.environ.get("CI"):
        raise pytest.UsageError("CI=true but the liggghts engine is not installed: run scripts/setup.sh")
    skip = pytest.mark.skip(reason="liggghts not installed (bash scripts/setup.sh installs it)")
    for item in items:
        # the mark, not the keywords: a parameter id "liggghts" of an engine-free test is a keyword too
        if item.get_closest_marker("liggghts") is not None:
            item.add_marker(skip)
