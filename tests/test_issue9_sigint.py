"""SIGINT ends a campaign's whole process tree, as SIGTERM does (issue 9: "Workers and their engine
processes must end with the main process (SIGTERM and SIGINT)").

tests/test_dem_kill.py sends SIGTERM to real tiny runs. Here the signal is SIGINT, sent two ways: to the
runner alone (``kill -INT``) and to its whole process group (Ctrl-C at a terminal). The engine is a
stand-in that ignores SIGINT and sleeps, so that it ends only if the worker ends it: the test needs no
DEM engine, and what it checks is the runner's process hygiene, not the engine's own reaction to a
signal. Two workers, each with an engine running, when the signal comes.
"""

import os
import pathlib
import signal
import stat
import subprocess
import sys
import time
import uuid

import pytest

from granflow.dem.campaign import CampaignLock
from granflow.dem.files import TMP_PREFIX

SCRIPT = """
import sys
from granflow.dem.campaign import Campaign
from granflow.dem.engine import EngineProfile
from granflow.dem.errors import Interrupted
from granflow.dem.plane import PlaneSetup

tiny = PlaneSetup(thickness=2.0, length=8.0, width=6.0, settle_time=0.1, kick_time=0.03, flow_time=0.05, dwell=0.5)
campaign = Campaign(sys.argv[1], (2.0,), (1, 2), tiny, EngineProfile(binary=sys.argv[2]), precision=8.0)
try:
    campaign.run(workers=2)
except Interrupted as exc:
    sys.exit(128 + exc.signum)
sys.exit(1 if campaign.failed else 0)
"""


def stand_in_engine(folder):
    """An 'engine' that records its pid, ignores SIGINT and sleeps: only a SIGTERM or SIGKILL ends it."""
    pids = folder / "engine-pids"
    script = folder / "sleeping-engine"
    script.write_text(f"#!/bin/sh\ntrap '' INT\necho $$ >> {pids}\nexec sleep 300\n")
    script.chmod(script.stat().st_mode | stat.S_IXUSR)
    return script, pids


def tagged_processes(tag):
    """Live (not zombie) processes whose environment carries the tag: the runner, its workers, engines."""
    found = []
    for entry in pathlib.Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            environ = (entry / "environ").read_bytes().split(b"\0")
            state = (entry / "stat").read_text().rsplit(")", 1)[1].split()[0]
        except OSError:
            continue
        if f"GRANFLOW_TEST_TAG={tag}".encode() in environ and state != "Z":
            found.append(int(entry.name))
    return found


def wait_for(condition, seconds):
    deadline = time.monotonic() + seconds
    while not condition():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.1)
    return True


@pytest.mark.parametrize("target", ["runner", "group"])
def test_sigint_ends_the_runner_its_workers_and_their_engines(tmp_path, target):
    if sys.platform != "linux":
        pytest.skip("the orphan check reads /proc")
    engine, pids = stand_in_engine(tmp_path)
    out, tag = tmp_path / "campaign", uuid.uuid4().hex
    proc = subprocess.Popen([sys.executable, "-c", SCRIPT, str(out), str(engine)],
                            env=dict(os.environ, GRANFLOW_TEST_TAG=tag), start_new_session=True,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        started = wait_for(lambda: pids.exists() and len(pids.read_text().split()) == 2, 60)
        assert started, f"the two engines did not start: {proc.poll()=}"
        engines = [int(p) for p in pids.read_text().split()]
        assert set(engines) <= set(tagged_processes(tag))
        if target == "runner":
            os.kill(proc.pid, signal.SIGINT)
        else:
            os.killpg(proc.pid, signal.SIGINT)  # the session leader's group: runner, workers, engines
        output, _ = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == 128 + signal.SIGINT, output
    # the engines ignored SIGINT: they are gone only because their workers ended them
    assert wait_for(lambda: not tagged_processes(tag), 5.0), f"orphans: {tagged_processes(tag)}\n{output}"
    assert not any(pathlib.Path(f"/proc/{pid}").exists() and pid in tagged_processes(tag) for pid in engines)
    # nothing recorded as done, nothing half written, and the folder is free for the rerun
    assert not list((out / "results").glob("*.json")) if (out / "results").exists() else True
    assert not list(out.rglob(f"{TMP_PREFIX}*"))
    with CampaignLock(out):
        pass
