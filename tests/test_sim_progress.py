"""Long work says how long is left: the batch simulator's progress lines carry an estimate."""

from __future__ import annotations

import io

from kobot.sim import progress


def test_progress_lines_say_the_time_left_at_the_pace_so_far(monkeypatch):
    now = [100.0]
    monkeypatch.setattr(progress.time, "monotonic", lambda: now[0])
    out = io.StringIO()
    bar = progress.ProgressBar(200, "kobot experiment", stream=out)
    bar.update(0)
    now[0] = 130.0            # 30 s for a quarter: 90 s to go
    bar.update(50)
    now[0] = 160.0
    bar.update(100)
    now[0] = 220.0
    bar.update(200)
    lines = out.getvalue().splitlines()
    assert lines[0] == "kobot experiment   0 % (0.0 s, time left unknown)"
    assert lines[1] == "kobot experiment  20 % (30.0 s, ~90 s left)"
    assert lines[2] == "kobot experiment  50 % (60.0 s, ~60 s left)"
    assert lines[3] == "kobot experiment 100 % (120.0 s, done)"


def test_a_long_wait_is_said_in_minutes():
    bar = progress.ProgressBar(100, enabled=False)
    bar.t0 = 0.0
    bar.done = 10
    assert bar.time_left(now=60.0) == "~9 min left"


def test_no_estimate_from_the_first_sliver_of_work():
    bar = progress.ProgressBar(100_000, enabled=False)
    bar.t0 = 0.0
    bar.done = 10   # the first report: mostly the workers' start
    assert bar.time_left(now=8.0) == "time left unknown"
    bar.done = 10_000
    assert bar.time_left(now=10.0) == "~90 s left"
