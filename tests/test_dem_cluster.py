"""Campaign.run on the cluster path: a real submitit executor in its local mode and a dask.distributed
local cluster's executor, tiny real runs, and a worker that dies mid-run.

The engine is a wrapper around liggghts that, the first time it is started in a test, kills the worker
process that started it (SIGKILL: as an out-of-memory kill or a lost node would), and afterwards runs
liggghts. The campaign must report that run failed, record no result for it, and complete it on rerun.
"""

import stat

import pytest

from granflow.dem.campaign import CSV_NAME, Campaign, read_table
from granflow.dem.engine import EngineProfile
from granflow.dem.plane import PlaneSetup

pytestmark = pytest.mark.liggghts

# One preparation and one probe per run: the bisection's first bracket [15, 30] is already finer than 16.
TINY = PlaneSetup(thickness=2.0, length=8.0, width=6.0, settle_time=0.1, kick_time=0.03, flow_time=0.05, dwell=0.5)
PRECISION = 16.0


def killer_engine(folder):
    """An engine binary that kills its parent (the worker) once, then is liggghts."""
    marker = folder / "killed-once"
    script = folder / "engine-that-kills-its-worker"
    script.write_text(f"""#!/bin/sh
if [ ! -e "{marker}" ]; then
    touch "{marker}"
    kill -KILL $PPID
    exit 1
fi
exec liggghts "$@"
""")
    script.chmod(script.stat().st_mode | stat.S_IXUSR)
    return EngineProfile(binary=str(script))


def run_twice(tmp_path, executor):
    out = tmp_path / "campaign"
    campaign = Campaign(out, (2.0,), (1, 2), TINY, killer_engine(tmp_path), precision=PRECISION)
    lines = []
    rows = campaign.run(executor, log=lines.append)
    # The run whose worker died failed; a cluster may also fail the tasks it had queued on that worker.
    assert campaign.failed, lines
    for key in campaign.failed:
        assert any(f"{key} FAILED" in line for line in lines)
        assert not (out / "results" / f"{key}.json").exists()
        assert (out / "results" / f"{key}.error.txt").exists()
    assert len(rows) == 2 - len(campaign.failed)

    again = Campaign(out, (2.0,), (1, 2), TINY, killer_engine(tmp_path), precision=PRECISION)
    assert [s["key"] for s in again.pending()] == sorted(campaign.failed)
    rows = again.run(executor, log=lines.append)
    assert again.failed == []
    assert [(r["R_nominal"], r["seed"]) for r in rows] == [(2.0, 1), (2.0, 2)]
    assert read_table(out / CSV_NAME) == rows
    assert all(15.0 <= r["bracket_low"] < r["theta_stop"] < r["bracket_high"] <= 30.0 for r in rows)


def test_submitit_local_executor(tmp_path):
    submitit = pytest.importorskip("submitit", reason="pip install -e '.[test]' installs submitit")
    executor = submitit.LocalExecutor(folder=str(tmp_path / "submitit-logs"))
    executor.update_parameters(timeout_min=5)
    run_twice(tmp_path, executor)


def test_dask_local_cluster_executor(tmp_path):
    pytest.importorskip("distributed", reason="pip install -e '.[test]' installs dask[distributed]")
    import dask
    from distributed import Client, LocalCluster

    # A task whose worker died is not retried elsewhere: the campaign sees it fail and reruns it itself.
    with dask.config.set({"distributed.scheduler.allowed-failures": 0}):
        with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None,
                          local_directory=str(tmp_path / "dask")) as cluster, Client(cluster) as client:
            run_twice(tmp_path, client.get_executor())
