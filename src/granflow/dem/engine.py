"""The seam between granflow and a DEM engine: how to call it, and one run in its own directory.

An EngineProfile says how to launch the engine (binary, MPI launcher, ranks); `run_deck` writes the
resolved deck into a run directory, runs it there, keeps stdout, stderr and the log beside it, and
raises a specific error unless the run is trustworthy. Nothing here knows about inclined planes or
heaps: another engine (LAMMPS `pair granular`) would be another profile and deck family.
"""

from __future__ import annotations

import dataclasses
import os
import pathlib
import re
import shutil
import subprocess
import time

from granflow.dem.errors import LostGrains, RunFailed, RunIncomplete, SetupError, TimestepWarning
from granflow.dem.parsers import parse_thermo

LOG_NAME = "log.liggghts"
DECK_NAME = "in.deck"
_TAIL_LINES = 25
_TIMESTEP_PATTERNS = (
    re.compile(r"time-step is [\d.]+ % of (rayleigh|hertz) time", re.IGNORECASE),
    re.compile(r"time step too large or skin too small", re.IGNORECASE),
)
_VERSION = re.compile(r"^LIGGGHTS \(Version ([^,)]+)", re.MULTILINE)


@dataclasses.dataclass(frozen=True)
class EngineProfile:
    """How to call the engine.

    Attributes
    ----------
    binary : str
        Engine executable, a name on PATH or a path.
    ranks : int
        MPI ranks per run; 1 runs the binary directly, without a launcher.
    launcher : tuple of str
        MPI launcher argv; "{ranks}" is replaced by the rank count. On a cluster use e.g.
        ("srun", "-n", "{ranks}") inside an allocation.
    timeout : float or None
        Wall-clock limit for one engine call. [s]
    line_buffered : bool
        Run the engine under `stdbuf -oL` so that an error message is not lost in a buffer on abort.
    """

    binary: str = "liggghts"
    ranks: int = 1
    launcher: tuple = ("mpirun", "-np", "{ranks}")
    timeout: float | None = None
    line_buffered: bool = True

    def __post_init__(self):
        if not isinstance(self.ranks, int) or self.ranks < 1:
            raise ValueError(f"ranks = {self.ranks!r} must be an integer >= 1")

    def argv(self, deck=DECK_NAME, log=LOG_NAME):
        """The command line for one run, as an argv list."""
        engine = [self.binary, "-in", deck, "-log", log]
        if self.line_buffered and shutil.which("stdbuf"):
            # LIGGGHTS writes its ERROR line through stdio and then aborts: unbuffered, it reaches the files.
            engine = ["stdbuf", "-oL", "-eL"] + engine
        if self.ranks == 1:
            return engine
        return [part.replace("{ranks}", str(self.ranks)) for part in self.launcher] + engine

    def environment(self):
        """Environment for the engine: one OpenMP thread, and Open MPI allowed to run as root."""
        env = dict(os.environ)
        env.setdefault("OMP_NUM_THREADS", "1")
        if hasattr(os, "geteuid") and os.geteuid() == 0:
            env.setdefault("OMPI_ALLOW_RUN_AS_ROOT", "1")
            env.setdefault("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1")
        return env

    def check(self):
        """Raise SetupError unless the engine (and the launcher, for ranks > 1) can be found."""
        if shutil.which(self.binary) is None:
            raise SetupError(
                f"DEM engine {self.binary!r} not found on PATH; install it with `bash scripts/setup.sh` "
                "(Debian package liggghts) or pass the path of your build"
            )
        if self.ranks > 1 and shutil.which(self.launcher[0]) is None:
            raise SetupError(
                f"MPI launcher {self.launcher[0]!r} not found for ranks = {self.ranks}; install openmpi-bin "
                "or set the profile's launcher"
            )


@dataclasses.dataclass(frozen=True)
class EngineRun:
    """A finished, checked engine run."""

    run_dir: pathlib.Path
    log: str
    thermo: list
    wall_time: float
    version: str


def log_tail(text, lines=_TAIL_LINES):
    return "\n".join(text.splitlines()[-lines:])


def engine_version(log_text):
    """The engine's version string from the head of its log ('' if absent)."""
    match = _VERSION.search(log_text)
    return match.group(1).strip() if match else ""


def check_log(log_text, returncode, run_dir):
    """Raise the error that fits a run's log and exit code; return silently for a good run."""
    tail = log_tail(log_text)
    lost = "Lost atoms" in log_text
    errors = [line for line in log_text.splitlines() if line.startswith("ERROR")]
    if lost:
        raise LostGrains("grains were lost from the domain", run_dir, tail)
    if errors:
        raise RunFailed(f"engine error: {errors[0]}", run_dir, tail)
    if returncode != 0:
        raise RunFailed(f"engine exited with status {returncode}", run_dir, tail)
    for pattern in _TIMESTEP_PATTERNS:
        match = pattern.search(log_text)
        if match:
            raise TimestepWarning(f"time step too large: '{match.group(0)}'", run_dir, tail)
    if "Loop time of" not in log_text:
        raise RunIncomplete("no 'Loop time of' in the log: the run did not finish", run_dir, tail)


def run_deck(profile, run_dir, deck_text, files=None):
    """Write `deck_text` (and extra `files`, name -> text) into run_dir, run the engine there, check it.

    Returns
    -------
    EngineRun

    Raises
    ------
    SetupError, RunFailed (LostGrains, TimestepWarning, RunIncomplete)
    """
    profile.check()
    run_dir = pathlib.Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / DECK_NAME).write_text(deck_text)
    for name, text in (files or {}).items():
        (run_dir / name).write_text(text)
    log_path = run_dir / LOG_NAME
    log_path.unlink(missing_ok=True)
    start = time.perf_counter()
    try:
        with open(run_dir / "stdout.txt", "w") as out, open(run_dir / "stderr.txt", "w") as err:
            done = subprocess.run(
                profile.argv(), cwd=run_dir, stdout=out, stderr=err, env=profile.environment(),
                timeout=profile.timeout, check=False,
            )
    except FileNotFoundError as exc:
        raise SetupError(f"cannot start the engine: {exc}", run_dir) from exc
    except subprocess.TimeoutExpired as exc:
        text = log_path.read_text(errors="replace") if log_path.exists() else ""
        raise RunIncomplete(f"engine exceeded its {profile.timeout} s limit", run_dir, log_tail(text)) from exc
    wall = time.perf_counter() - start
    text = log_path.read_text(errors="replace") if log_path.exists() else ""
    if not text:
        text = (run_dir / "stdout.txt").read_text(errors="replace")
    stderr_text = (run_dir / "stderr.txt").read_text(errors="replace")
    check_log(text + ("\n" + stderr_text if done.returncode != 0 else ""), done.returncode, run_dir)
    return EngineRun(run_dir=run_dir, log=text, thermo=parse_thermo(text), wall_time=wall, version=engine_version(text))
