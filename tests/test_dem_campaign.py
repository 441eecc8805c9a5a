"""Campaign bookkeeping that needs no engine: waiting on non-concurrent.futures jobs, summaries, and
the runs' progress lines."""

import sys

import pytest

from granflow.dem.campaign import completed, say, summarize


class PollingJob:
    """Stands for a cluster job handle (submitit's Job): done() and result(), no Future interface."""

    def __init__(self, ready_after):
        self.polls, self.ready_after = 0, ready_after

    def done(self):
        self.polls += 1
        return self.polls > self.ready_after

    def result(self):
        return self.ready_after


def test_completed_polls_jobs_that_are_not_futures():
    jobs = [PollingJob(2), PollingJob(0), PollingJob(1)]
    order = [job.result() for job in completed(jobs, poll=0.0)]
    assert order == [0, 1, 2]


def test_summary_takes_the_union_of_brackets_and_the_seed_spread():
    rows = [
        {"R_nominal": "4", "R_measured": "3.7", "theta_stop": "24.1", "bracket_low": "23.9", "bracket_high": "24.4"},
        {"R_nominal": "4", "R_measured": "3.7", "theta_stop": "23.2", "bracket_low": "23.0", "bracket_high": "23.4"},
        {"R_nominal": "2", "R_measured": "1.7", "theta_stop": "25.5", "bracket_low": "25.3", "bracket_high": "25.8"},
    ]
    first, second = summarize(rows)
    assert first["R_nominal"] == 2.0 and first["seed_std"] == 0.0 and first["n_seeds"] == 1
    assert second["theta_stop"] == pytest.approx(23.65)
    assert (second["low"], second["high"], second["error"]) == (23.0, 24.4, pytest.approx(0.7))
    assert second["seed_std"] == pytest.approx(0.6364, abs=1e-4)


class Writes:
    """Stands for an unbuffered stdout: keeps each write as the terminal would receive it."""

    def __init__(self):
        self.chunks = []

    def write(self, text):
        self.chunks.append(text)

    def flush(self):
        pass


def test_a_progress_line_is_one_write_so_runs_at_once_do_not_run_together(monkeypatch):
    # Under PYTHONUNBUFFERED, print("line") wrote the line and its newline apart, and two runs going at
    # once printed "... in 8 segments  L120-Q2000-s2: ..." on one line (2026-12-22).
    out = Writes()
    monkeypatch.setattr(sys, "stdout", out)
    say("  L120-Q2000-s1: running 8.4 s, in 8 segments")
    say("  L120-Q2000-s2: running 8.4 s, in 8 segments")
    assert out.chunks == ["  L120-Q2000-s1: running 8.4 s, in 8 segments\n",
                          "  L120-Q2000-s2: running 8.4 s, in 8 segments\n"]
