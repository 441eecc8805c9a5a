"""What can go wrong when driving a DEM engine, each failure its own exception.

SetupError: the engine is not there. ConfigError: the set-up asked for is impossible. RunFailed and
its subclasses: the engine ran and the run cannot be trusted. OutputError: its files cannot be read.
Every run-level error carries the run directory and the tail of the engine's log.
"""

from __future__ import annotations


class DEMError(Exception):
    """Base class of the driver's errors."""

    def __init__(self, message, run_dir=None, log_tail=""):
        self.run_dir = run_dir
        self.log_tail = log_tail
        where = f" [run directory: {run_dir}]" if run_dir is not None else ""
        super().__init__(message + where)

    def details(self):
        """The message and the log's tail, for a report."""
        return f"{self}\n--- end of log ---\n{self.log_tail}" if self.log_tail else str(self)


class SetupError(DEMError):
    """The engine (or its MPI launcher) cannot be found or started."""


class ConfigError(DEMError, ValueError):
    """A set-up parameter is out of range or inconsistent; nothing was run."""


class RunFailed(DEMError):
    """The engine exited non-zero or wrote ERROR."""


class RunIncomplete(RunFailed):
    """The log has no 'Loop time of' for a run that should have finished."""


class LostGrains(RunFailed):
    """Grains left the domain, which the set-up does not allow."""


class TimestepWarning(RunFailed):
    """fix check/timestep/gran says the time step is too large for the contact model."""


class OutputError(DEMError):
    """An output file is missing or cannot be parsed."""


class CampaignBusy(DEMError):
    """Another runner holds the campaign folder's lock."""


class Interrupted(BaseException):
    """A campaign was stopped by a signal (SIGTERM, SIGINT); what finished is saved.

    A BaseException, as KeyboardInterrupt is, so that no `except Exception` on the way swallows it.
    """

    def __init__(self, signum):
        import signal

        self.signum = int(signum)
        super().__init__(f"interrupted by {signal.Signals(self.signum).name}; rerun the same command to resume")
