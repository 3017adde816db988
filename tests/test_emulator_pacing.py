"""An emulated swarm paced to the wall clock (`kobot emulate`'s default) keeps virtual time with
the wall clock: after a stall (a loaded machine, a process stopped and continued) it does not
burst through the lag, which a controller talking to it would see as time jumping ahead."""

from __future__ import annotations

import types

import kobot.emulator.swarm as swarm_module
from kobot.emulator.swarm import REALTIME_CATCH_UP_S, EmulatedSwarm, emulator_world_config


class _Wall:
    """A wall clock the test moves: each wait passes exactly the time asked."""

    def __init__(self):
        self.t = 1000.0

    def monotonic(self):
        return self.t

    def sleep(self, s):
        self.t += max(s, 0.0)


class _Stop:
    def __init__(self, wall, swarm, until_virtual_s):
        self.wall, self.swarm, self.until = wall, swarm, until_virtual_s

    def is_set(self):
        return self.swarm.time_s >= self.until

    def wait(self, s):
        self.wall.sleep(s)
        return False


def _paced_run(monkeypatch, stall_at_s, stall_s, until_s):
    wall = _Wall()
    monkeypatch.setattr(swarm_module, "time", types.SimpleNamespace(monotonic=wall.monotonic,
                                                                    sleep=wall.sleep))
    swarm = EmulatedSwarm(1, emulator_world_config(), seed=1)
    step = swarm.step
    trace = []

    def step_and_record():
        if abs(swarm.time_s - stall_at_s) < 1e-9:
            wall.sleep(stall_s)  # this tick took stall_s of wall time
        step()
        trace.append((wall.t, swarm.time_s))

    monkeypatch.setattr(swarm, "step", step_and_record)
    swarm.run(realtime=True, stop_event=_Stop(wall, swarm, until_s))
    return trace


def test_after_a_stall_virtual_time_never_gains_more_than_the_catch_up_on_the_wall_clock(monkeypatch):
    trace = _paced_run(monkeypatch, stall_at_s=0.5, stall_s=2.0, until_s=2.0)
    w_stall = next(w for w, v in trace if v > 0.51)  # the stalled tick's end
    after = [(w, v) for w, v in trace if w >= w_stall]
    for i, (w0, v0) in enumerate(after):
        for w1, v1 in after[i + 1:]:
            assert (v1 - v0) - (w1 - w0) <= REALTIME_CATCH_UP_S + 0.021, (w0, v0, w1, v1)
    # ... and it does go on: the 1.5 virtual seconds after the stall took about 1.5 s of wall time
    assert trace[-1][1] >= 2.0
    assert 1.3 <= trace[-1][0] - w_stall <= 1.6


def test_without_a_stall_virtual_time_follows_the_wall_clock(monkeypatch):
    trace = _paced_run(monkeypatch, stall_at_s=-1.0, stall_s=0.0, until_s=1.0)
    w_start = trace[0][0] - 0.02
    for w, v in trace:
        assert abs((w - w_start) - v) <= 0.021
