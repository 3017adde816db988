"""An emulated swarm's ground truth for `kobot swarm` (the dashboard's arena view).

A robot's status says what its controller believes (odometry in its own frame); the emulator
knows where every robot really is. With a swarm key, ``kobot emulate --serve ...`` sends that
truth twice a second as a signed status datagram from the reserved sender
``supervision.WORLD_SENDER``: the arena, the cue, each robot's pose and track speeds, keyed by
the robot's RnB ID. Real robots have no such sender; the motion-capture log plays that part.
"""

from __future__ import annotations

import socket
import time

from kobot.controller import supervision_wire as sv
from kobot.world.truthlog import arena_of

WORLD_PERIOD_S = 0.5


class WorldStatusSender:
    def __init__(self, swarm, key: bytes, destinations: list[tuple[str, int]],
                 period_s: float = WORLD_PERIOD_S, clock=time.monotonic):
        self.swarm = swarm
        self._key = key
        self.destinations = list(destinations)
        self.period_s = period_s
        self._clock = clock
        self._next = clock()
        self._sequence = time.time_ns() // 1000
        self.sent = 0
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_BROADCAST, 1)
        self._sock.setblocking(False)

    def body(self) -> dict:
        sw = self.swarm
        cfg = sw.config
        cx, cy = cfg.cue_centre_m
        with sw.lock:
            poses = sw.poses()
            speeds = [(float(sw.v_left[0, i]), float(sw.v_right[0, i])) for i in range(sw.n)]
            t_s = sw.time_s
        return {"world": {
            "time_s": round(t_s, 2),
            "arena_m": [cfg.arena_width_m, cfg.arena_height_m],
            "cue": [cx, cy, cfg.cue_radius_m],
            # the arena in full (cue gradient, landmarks), as logs and the dashboard show it
            "arena": arena_of(cfg),
            "poses": {str(r.robot_id): [round(float(v), 4) for v in poses[r.index]]
                      for r in sw.robots},
            "track_speeds_m_s": {str(r.robot_id): [round(v, 4) for v in speeds[r.index]]
                                 for r in sw.robots},
        }}

    def maybe_send(self) -> None:
        now = self._clock()
        if now < self._next:
            return
        self._next = now + self.period_s
        self._sequence += 1
        data = sv.encode(self._key, sv.KIND_STATUS, sv.WORLD_SENDER, self._sequence, self.body())
        for dest in self.destinations:
            try:
                self._sock.sendto(data, dest)
                self.sent += 1
            except OSError:
                pass

    def close(self) -> None:
        self._sock.close()
