"""The seam between granflow and a DEM engine: how to call it, and one run in its own directory.

An :class:`EngineFamily` says what an engine is (its default binary, where its decks live, its log's
name, how its log states the version and a time step that is too large); :data:`ENGINES` is the fixed
registry of the families granflow knows. An :class:`EngineProfile` says how to launch one (family,
binary, MPI launcher, ranks), from code, a TOML file or environment variables
(:meth:`EngineProfile.from_config`). `run_deck` writes the resolved deck into a run directory, runs it
there in its own process group (killed with it if the run is interrupted, and by the kernel if the
process that started it dies), keeps stdout, stderr and the log beside it, and raises a specific error
unless the run is trustworthy. Nothing here knows about inclined planes or heaps.
"""

from __future__ import annotations

import dataclasses
import os
import pathlib
import re
import shlex
import shutil
import signal
import subprocess
import sys
import time

from granflow.dem import lammps as _lammps
from granflow.dem.errors import ConfigError, LostGrains, RunFailed, RunIncomplete, SetupError, TimestepWarning
from granflow.dem.parsers import parse_thermo

DECK_NAME = "in.deck"
#: The engine's captured standard output in its run folder (current where its own log is buffered).
STDOUT_NAME = "stdout.txt"
_TAIL_LINES = 25
#: Seconds an interrupted engine gets between SIGTERM and SIGKILL.
KILL_GRACE = 3.0


@dataclasses.dataclass(frozen=True)
class EngineFamily:
    """What granflow knows about one DEM engine.

    Attributes
    ----------
    name : str
        Registry key, as `EngineProfile.engine` names it.
    binary : str
        Default executable.
    deck_dir : str
        Folder of its deck templates inside the `granflow.dem` package.
    log_name : str
        Log file the engine writes (passed as `-log`).
    version : re.Pattern
        Finds the version in the log's head (group 1).
    timestep_patterns : tuple of re.Pattern
        Log lines that say the time step is too large for the contact model.
    lost_marker : str
        Log text that says grains left the domain.
    stopped_marker : str
        Log text that says the engine caught a signal and ended its run early ('' where it has no such
        handling): LIGGGHTS writes a forced restart on SIGTERM and exits as if the deck had finished.
    launcher : tuple of str
        Default MPI launcher argv ("{ranks}": the rank count), its executable an absolute path where it
        was found: each engine is launched by the MPI its binary links.
    launcher_hint : str
        How to install that launcher (for the error when it is missing).
    binary_hint : str
        How to install the engine itself (for the error when it is missing).
    """

    name: str
    binary: str
    deck_dir: str
    log_name: str
    version: re.Pattern
    timestep_patterns: tuple = ()
    lost_marker: str = "Lost atoms"
    stopped_marker: str = ""
    launcher: tuple = ("mpirun", "-np", "{ranks}")
    launcher_hint: str = "install the MPI the engine was built with"
    binary_hint: str = "install the engine"


def _which_outside_venv(name):
    """`name` on PATH, skipping the running virtual environment's bin folder (None if not found).

    The `lammps[mpi]` wheel installs MPICH's `mpirun` and `mpiexec` there, which shadow the system's
    Open MPI ones once the environment is activated.
    """
    venv_bin = os.path.realpath(os.path.dirname(sys.executable))
    path = os.pathsep.join(entry for entry in os.environ.get("PATH", "").split(os.pathsep)
                           if entry and os.path.realpath(entry) != venv_bin)
    return shutil.which(name, path=path)


def openmpi_launcher():
    """Launcher argv for LIGGGHTS (Debian's package links Open MPI): `mpirun.openmpi`, else an `mpirun`
    outside the virtual environment, as an absolute path; the bare `mpirun` if neither is found."""
    for name in ("mpirun.openmpi", "mpirun"):
        found = _which_outside_venv(name)
        if found:
            return (found, "-np", "{ranks}")
    return ("mpirun", "-np", "{ranks}")


#: The engines granflow can drive: name -> family. A second engine is one more entry (and its decks).
ENGINES = {
    "liggghts": EngineFamily(
        name="liggghts", binary="liggghts", deck_dir="decks", log_name="log.liggghts",
        version=re.compile(r"^LIGGGHTS \(Version ([^,)]+)", re.MULTILINE),
        timestep_patterns=(
            re.compile(r"time-step is [\d.]+ % of (rayleigh|hertz) time", re.IGNORECASE),
            re.compile(r"time step too large or skin too small", re.IGNORECASE),
        ),
        stopped_marker="Forced restart written",
        launcher=openmpi_launcher(), launcher_hint="install openmpi-bin (Debian), the MPI the liggghts package links",
        binary_hint="install it with `bash scripts/setup.sh` (Debian package liggghts)",
    ),
    # LAMMPS from the `lammps[mpi]` wheel (granflow.dem.lammps: binary, decks/lammps, contact mapping).
    "lammps": EngineFamily(
        name="lammps", binary=_lammps.default_binary(), deck_dir=_lammps.DECK_DIR, log_name=_lammps.LOG_NAME,
        version=_lammps.VERSION_PATTERN, launcher=_lammps.default_launcher(),
        launcher_hint="install the lammps[mpi] wheel (bash scripts/setup.sh), which ships MPICH's mpiexec beside lmp",
        binary_hint="install it with `bash scripts/setup.sh` (the lammps[mpi] wheel, into the virtual environment)",
    ),
}

#: Log name of the default engine, kept for callers that predate the registry.
LOG_NAME = ENGINES["liggghts"].log_name


def register_engine(family):
    """Add an engine family to :data:`ENGINES` (its decks must ship in `granflow/dem/<deck_dir>/`)."""
    if not isinstance(family, EngineFamily):
        raise TypeError(f"family must be an EngineFamily, got {type(family).__name__}")
    ENGINES[family.name] = family
    return family


def engine_family(name):
    """The registered family called `name`; ConfigError naming the known ones otherwise."""
    try:
        return ENGINES[name]
    except (KeyError, TypeError):
        raise ConfigError(f"engine = {name!r} is not one of the known engines {tuple(ENGINES)}") from None


#: Environment variables read by EngineProfile.from_config, and the profile field each sets.
ENV_VARIABLES = {
    "GRANFLOW_ENGINE": "engine", "GRANFLOW_ENGINE_BINARY": "binary", "GRANFLOW_RANKS": "ranks",
    "GRANFLOW_LAUNCHER": "launcher", "GRANFLOW_TIMEOUT": "timeout",
}
CONFIG_VARIABLE = "GRANFLOW_CONFIG"


@dataclasses.dataclass(frozen=True)
class EngineProfile:
    """How to call the engine.

    Attributes
    ----------
    binary : str
        Engine executable, a name on PATH or a path; empty means the family's default (`liggghts`).
    ranks : int
        MPI ranks per run; 1 runs the binary directly, without a launcher.
    launcher : tuple of str or None
        MPI launcher argv; "{ranks}" is replaced by the rank count. None (or empty) means the family's
        (:attr:`EngineFamily.launcher`): Open MPI's `mpirun` for LIGGGHTS, the `lammps` wheel's MPICH
        `mpiexec` for LAMMPS. On a cluster use e.g. ("srun", "-n", "{ranks}") inside an allocation.
    timeout : float or None
        Wall-clock limit for one engine call. [s]
    line_buffered : bool
        Run the engine under `stdbuf -oL` so that an error message is not lost in a buffer on abort.
    engine : str
        Engine family, a key of :data:`ENGINES`; it selects the deck family and the log's format.
    """

    binary: str = ""
    ranks: int = 1
    launcher: tuple | None = None
    timeout: float | None = None
    line_buffered: bool = True
    engine: str = "liggghts"

    def __post_init__(self):
        family = engine_family(self.engine)
        if isinstance(self.ranks, bool) or not isinstance(self.ranks, int) or self.ranks < 1:
            raise ConfigError(f"ranks = {self.ranks!r} must be an integer >= 1")
        if not isinstance(self.binary, str):
            raise ConfigError(f"binary = {self.binary!r} must be a string")
        if not self.binary:
            object.__setattr__(self, "binary", family.binary)
        launcher = self.launcher or family.launcher
        launcher = (launcher.split() if isinstance(launcher, str) else tuple(launcher))
        if not launcher or not all(isinstance(part, str) and part for part in launcher):
            raise ConfigError(f"launcher = {self.launcher!r} must be a non-empty list of words")
        object.__setattr__(self, "launcher", tuple(launcher))
        if self.timeout is not None and (isinstance(self.timeout, bool) or not isinstance(self.timeout, (int, float))
                                         or not self.timeout > 0):
            raise ConfigError(f"timeout = {self.timeout!r} must be a positive number of seconds or None")

    @property
    def family(self):
        return ENGINES[self.engine]

    @property
    def log_name(self):
        return self.family.log_name

    @classmethod
    def from_config(cls, path=None, environ=None, **overrides):
        """A profile from, in rising precedence: the defaults, a TOML file, environment variables, overrides.

        Parameters
        ----------
        path : path, optional
            TOML file with an ``[engine]`` table (keys: engine, binary, ranks, launcher, timeout,
            line_buffered); default: the file named by ``GRANFLOW_CONFIG``, if set.
        environ : mapping, optional
            Environment to read (default ``os.environ``): ``GRANFLOW_ENGINE`` (family),
            ``GRANFLOW_ENGINE_BINARY``, ``GRANFLOW_RANKS``, ``GRANFLOW_LAUNCHER`` (words),
            ``GRANFLOW_TIMEOUT`` (s).
        overrides
            Field values; None leaves the value from the file or environment.

        Raises
        ------
        ConfigError
            A file that cannot be read or has unknown keys, or a value out of range.
        """
        import tomllib

        environ = os.environ if environ is None else environ
        fields = {f.name for f in dataclasses.fields(cls)}
        values = {}
        path = path if path is not None else environ.get(CONFIG_VARIABLE) or None
        if path is not None:
            try:
                table = tomllib.loads(pathlib.Path(path).read_text()).get("engine", {})
            except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
                raise ConfigError(f"engine configuration {path}: {exc}") from None
            if not isinstance(table, dict):
                raise ConfigError(f"engine configuration {path}: [engine] must be a table")
            unknown = sorted(set(table) - fields)
            if unknown:
                raise ConfigError(f"engine configuration {path}: unknown keys {unknown}; known: {sorted(fields)}")
            values.update(table)
        for variable, name in ENV_VARIABLES.items():
            text = environ.get(variable)
            if text is None or text == "":
                continue
            if name == "ranks":
                try:
                    values[name] = int(text)
                except ValueError:
                    raise ConfigError(f"{variable} = {text!r} must be an integer >= 1") from None
            elif name == "timeout":
                try:
                    values[name] = float(text)
                except ValueError:
                    raise ConfigError(f"{variable} = {text!r} must be a number of seconds") from None
            elif name == "launcher":
                values[name] = tuple(shlex.split(text))
            else:
                values[name] = text
        unknown = sorted(set(overrides) - fields)
        if unknown:
            raise TypeError(f"unknown EngineProfile fields {unknown}")
        values.update({k: v for k, v in overrides.items() if v is not None})
        return cls(**values)

    def argv(self, deck=DECK_NAME, log=None):
        """The command line for one run, as an argv list."""
        engine = [self.binary, "-in", deck, "-log", log or self.log_name]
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
                f"DEM engine {self.family.name} ({self.binary!r}) not found; {self.family.binary_hint}, "
                "or pass the path of your build (--binary, GRANFLOW_ENGINE_BINARY)"
            )
        if self.ranks > 1 and shutil.which(self.launcher[0]) is None:
            raise SetupError(
                f"MPI launcher {self.launcher[0]!r} not found for ranks = {self.ranks}; "
                f"{self.family.launcher_hint}, or set the profile's launcher"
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


def engine_version(log_text, family=None):
    """The engine's version string from the head of its log ('' if absent)."""
    match = (family or ENGINES["liggghts"]).version.search(log_text)
    return match.group(1).strip() if match else ""


def check_log(log_text, returncode, run_dir, family=None, end_marker="", screen_text=""):
    """Raise the error that fits a run's log and exit code; return silently for a good run.

    `end_marker`: text the deck prints as its last command; a log without it did not reach the end of
    its deck (an engine stopped from outside, which LIGGGHTS reports as a finished run). `screen_text`,
    the engine's captured stdout, is read for the family's stopped_marker too."""
    family = family or ENGINES["liggghts"]
    tail = log_tail(log_text)
    if family.stopped_marker and family.stopped_marker in log_text + screen_text:
        raise RunIncomplete(f"the engine was stopped by a signal and ended its run early ('{family.stopped_marker}')",
                            run_dir, tail)
    errors = [line for line in log_text.splitlines() if line.startswith("ERROR")]
    if family.lost_marker in log_text:
        raise LostGrains("grains were lost from the domain", run_dir, tail)
    if errors:
        raise RunFailed(f"engine error: {errors[0]}", run_dir, tail)
    if returncode != 0:
        raise RunFailed(f"engine exited with status {returncode}", run_dir, tail)
    for pattern in family.timestep_patterns:
        match = pattern.search(log_text)
        if match:
            raise TimestepWarning(f"time step too large: '{match.group(0)}'", run_dir, tail)
    if "Loop time of" not in log_text:
        raise RunIncomplete("no 'Loop time of' in the log: the run did not finish", run_dir, tail)
    if end_marker and end_marker not in log_text:
        raise RunIncomplete(f"no '{end_marker}' in the log: the deck did not reach its end", run_dir, tail)


def _tied_to_parent(argv):
    """argv run so that the kernel sends it SIGTERM when the process that started it dies (Linux)."""
    setpriv = shutil.which("setpriv")
    return [setpriv, "--pdeathsig", "TERM", "--"] + list(argv) if setpriv else list(argv)


def end_process_group(proc, grace=KILL_GRACE):
    """SIGTERM the process group led by `proc`, then SIGKILL what is left after `grace` seconds."""
    for sig, wait in ((signal.SIGTERM, grace), (signal.SIGKILL, grace)):
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            pass
        try:
            proc.wait(timeout=wait)
        except subprocess.TimeoutExpired:
            continue
        try:  # the leader is gone; make sure its group (MPI ranks) is too
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        return


#: Engine processes this process started and has not yet seen end (see :func:`end_all_engines`).
_LIVE = set()


def end_all_engines():
    """End every engine process group this process started that is still running (for signal handlers)."""
    for proc in list(_LIVE):
        end_process_group(proc, grace=1.0)
        _LIVE.discard(proc)


def run_deck(profile, run_dir, deck_text, files=None, end_marker=""):
    """Write `deck_text` (and extra `files`, name -> text) into run_dir, run the engine there, check it
    (:func:`check_log`; `end_marker`, the text the deck's last command prints, must be in the log).

    The engine runs in its own process group. If this call is interrupted (a signal turned into an
    exception, KeyboardInterrupt, a timeout), the whole group is terminated before the exception goes on.

    Returns
    -------
    EngineRun

    Raises
    ------
    SetupError, RunFailed (LostGrains, TimestepWarning, RunIncomplete)
    """
    profile.check()
    family = profile.family
    run_dir = pathlib.Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / DECK_NAME).write_text(deck_text)
    for name, text in (files or {}).items():
        (run_dir / name).write_text(text)
    log_path = run_dir / profile.log_name
    log_path.unlink(missing_ok=True)
    start = time.perf_counter()
    with open(run_dir / STDOUT_NAME, "w") as out, open(run_dir / "stderr.txt", "w") as err:
        try:
            proc = subprocess.Popen(_tied_to_parent(profile.argv()), cwd=run_dir, stdout=out, stderr=err,
                                    env=profile.environment(), start_new_session=True)
        except FileNotFoundError as exc:
            raise SetupError(f"cannot start the engine: {exc}", run_dir) from exc
        _LIVE.add(proc)
        try:
            returncode = proc.wait(timeout=profile.timeout)
        except subprocess.TimeoutExpired as exc:
            end_process_group(proc)
            text = log_path.read_text(errors="replace") if log_path.exists() else ""
            raise RunIncomplete(f"engine exceeded its {profile.timeout} s limit", run_dir, log_tail(text)) from exc
        except BaseException:
            end_process_group(proc)
            raise
        finally:
            _LIVE.discard(proc)
    wall = time.perf_counter() - start
    text = log_path.read_text(errors="replace") if log_path.exists() else ""
    if not text:
        text = (run_dir / STDOUT_NAME).read_text(errors="replace")
    stderr_text = (run_dir / "stderr.txt").read_text(errors="replace")
    check_log(text + ("\n" + stderr_text if returncode != 0 else ""), returncode, run_dir, family, end_marker,
              screen_text=(run_dir / STDOUT_NAME).read_text(errors="replace"))
    return EngineRun(run_dir=run_dir, log=text, thermo=parse_thermo(text), wall_time=wall,
                     version=engine_version(text, family))
