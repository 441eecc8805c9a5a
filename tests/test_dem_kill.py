"""A campaign killed at random moments and resumed: every run done exactly once, no orphan, no half file.

Real tiny inclined-plane runs (about a hundred grains, a few seconds each), one worker, a campaign
process in its own session sent SIGTERM at five moments drawn from a seeded generator.
"""

import json
import os
import pathlib
import signal
import subprocess
import sys
import time
import uuid

import numpy as np
import pytest

from granflow.dem.campaign import CSV_NAME, TABLES, read_table
from granflow.dem.files import TMP_PREFIX, read_result

pytestmark = pytest.mark.liggghts

SCRIPT = """
import sys
from granflow.dem.campaign import Campaign
from granflow.dem.errors import Interrupted
from granflow.dem.plane import PlaneSetup

tiny = PlaneSetup(thickness=2.0, length=8.0, width=6.0, settle_time=0.1, kick_time=0.03, flow_time=0.05, dwell=0.5)
campaign = Campaign(sys.argv[1], (2.0,), (1, 2), tiny, precision=8.0)
try:
    campaign.run(workers=1)
except Interrupted as exc:
    sys.exit(128 + exc.signum)
sys.exit(1 if campaign.failed else 0)
"""

KEYS = ("R2-s1", "R2-s2")


def tagged_processes(tag):
    """Pids of live processes whose environment carries the test's tag (campaign, workers, engines)."""
    found = []
    for entry in pathlib.Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            environ = (entry / "environ").read_bytes()
            state = (entry / "stat").read_text().rsplit(")", 1)[1].split()[0]
        except OSError:
            continue
        if f"GRANFLOW_TEST_TAG={tag}".encode() in environ.split(b"\0") and state != "Z":
            found.append(int(entry.name))
    return found


def start(out, tag):
    env = dict(os.environ, GRANFLOW_TEST_TAG=tag)
    return subprocess.Popen([sys.executable, "-c", SCRIPT, str(out)], env=env, start_new_session=True,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def check_files(out, seen):
    """Every result file reads back whole, and one seen before is unchanged (never redone)."""
    for path in (out / "results").glob("*.json"):
        assert read_result(path, TABLES["plane"].required) is not None, f"half-written {path}"
        stamp = (path.stat().st_ino, path.stat().st_mtime_ns, path.read_bytes())
        assert seen.setdefault(path.name, stamp) == stamp, f"{path.name} was written twice"


def test_killed_campaign_resumes_to_every_run_done_once(tmp_path):
    if sys.platform != "linux":
        pytest.skip("the orphan check reads /proc")
    rng = np.random.default_rng(20261214)
    out, tag, seen, kills = tmp_path / "campaign", uuid.uuid4().hex, {}, 0
    while kills < 5:
        proc = start(out, tag)
        time.sleep(float(rng.uniform(0.3, 6.0)))
        if proc.poll() is not None:  # it finished before the kill: start again (nothing left to do ends it)
            proc.communicate()
            check_files(out, seen)
            if all((out / "results" / f"{k}.json").exists() for k in KEYS):
                break
            continue
        proc.send_signal(signal.SIGTERM)
        output, _ = proc.communicate(timeout=30)
        kills += 1
        # 128 + 15: the runner caught it and ended its tree; -15: it died before it had started anything
        assert proc.returncode in (128 + signal.SIGTERM, -signal.SIGTERM), output
        deadline = time.monotonic() + 2.0
        while tagged_processes(tag) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert tagged_processes(tag) == [], f"orphans after kill {kills}:\n{output}"
        check_files(out, seen)
    assert kills >= 5 or len(seen) == len(KEYS)
    proc = start(out, tag)
    output, _ = proc.communicate(timeout=120)
    assert proc.returncode == 0, output
    assert tagged_processes(tag) == []
    check_files(out, seen)
    assert sorted(seen) == [f"{k}.json" for k in KEYS]
    rows = read_table(out / CSV_NAME)
    assert [(r["R_nominal"], r["seed"]) for r in rows] == [(2.0, 1), (2.0, 2)]
    assert not list((out / "results").glob(f"{TMP_PREFIX}*"))
    for key in KEYS:  # each run directory holds one run: one preparation, not two interleaved (a rerun
        # that resumed it logs the preparation it read back again, saying so)
        log = (out / "runs" / key / "progress.log").read_text().splitlines()
        ran = [line for line in log if line.startswith("prepared") and "read back" not in line]
        assert len(ran) == 1, log
        assert json.loads((out / "results" / f"{key}.json").read_text())["key"] == key
