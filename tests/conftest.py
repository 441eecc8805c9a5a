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


@pytest.fixture(params=[pytest.param("liggghts", marks=pytest.mark.liggghts),
                        pytest.param("lammps", marks=pytest.mark.lammps)])
def engine_profile(request):
    """An EngineProfile of each engine in turn (its test marked as that engine's; skipped where the
    engine is not installed)."""
    from granflow.dem.engine import ENGINES, EngineProfile

    if shutil.which(ENGINES[request.param].binary) is None:
        pytest.skip(f"{request.param} is not installed")
    return EngineProfile(engine=request.param)
