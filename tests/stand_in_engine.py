"""A stand-in for `granflow.dem.templates.run_deck`, for the resume tests that replay whole chains of
stages without an engine: it writes the deck and its files where the real one would, records each run
folder in `runs`, and returns an engine run whose thermo blocks a subclass's `outputs` makes (writing
whatever else the stage leaves: restarts, logs, dumps)."""

from __future__ import annotations

import pathlib
from types import SimpleNamespace


class StandInEngine:
    wall_time = 1.0  # recorded per run [s]

    def __init__(self):
        self.runs = []

    def outputs(self, profile, run_dir, files):
        """The run's thermo blocks; writes what the stage leaves besides its deck."""
        raise NotImplementedError

    def __call__(self, profile, run_dir, deck_text, files=None, end_marker=""):
        run_dir = pathlib.Path(run_dir)
        (run_dir / "in.deck").write_text(deck_text)
        for name, text in (files or {}).items():
            (run_dir / name).write_text(text)
        self.runs.append(run_dir)
        thermo = self.outputs(profile, run_dir, files or {})
        return SimpleNamespace(thermo=thermo, wall_time=self.wall_time, version="fake", log="")
