"""The laptop's end of the supervision channel (`kobot swarm`): robots' statuses and commands.

A ``Supervisor`` listens on the swarm's supervision port for the robots' status datagrams (the
robots broadcast them, so it discovers every robot on the network without addresses), keeps the
latest status of each robot, and sends commands to robots, each to the address its status came
from, retrying until the robot acknowledges. See kobot.controller.supervision_wire for the format.

Freshness and origin: a status is signed, but a genuine status can be recorded and sent again
later by anyone (a robot that died would look alive). So a status is taken only

- when its sequence number is above the last one seen from that robot in the same session
  (the robot's run, ``session`` in its body); the highest (session, sequence) of every robot is
  kept in a seen-file (``seen_path``; ``kobot swarm`` keeps one per port under
  ``$XDG_STATE_HOME/kobot``), so a restarted supervisor refuses what it saw before, and
- when it comes from the robot's *verified* address: the first status of a robot, a status
  from another address than the verified one and a status of a new session are not trusted
  until the robot answers a signed challenge (a ``ping`` command naming that session, sent to
  that address; its signed ack echoes the challenge's fresh sequence number, which no recording
  holds). A robot heard but not verified is listed as stale; a verified robot's view (and the
  address its commands go to) changes only with statuses from its verified address, or an ack.
"""

from __future__ import annotations

import base64
import hashlib
import json
import logging
import math
import os
import secrets
import shutil
import socket
import time
from dataclasses import dataclass, field
from pathlib import Path

from kobot.controller import supervision_wire as sv
from kobot.controller.config import check_swarm_key

log = logging.getLogger(__name__)

DEFAULT_STALE_S = 3.0     # a robot whose last status is older than this is marked stale
CHALLENGE_RETRY_S = 0.5   # an unanswered challenge is sent again after this long ...
CHALLENGE_TTL_S = 10.0    # ... and any of them answered within this long counts
MAX_DRAIN = 4096          # datagrams `receive` reads past its deadline (what is queued)
SEQUENCE_MAX = 2 ** 64 - 1   # the header's sequence field (u64)
SEEN_SAVE_S = 5.0         # the seen-file is written at most this often (and at close)
RETRY_S = 0.1             # a command is sent again after this long without its ack ...
COMMAND_TIMEOUT_S = 3.0   # ... until acknowledged or this long has passed
STOP_TIMEOUT_S = 10.0     # ... (`stop` is repeated for longer: it must get through)


def load_swarm_settings(path: str | Path) -> tuple[bytes, int | None]:
    """(key, supervision port or None) from a TOML file's [swarm] table; ValueError names the
    problem."""
    try:
        import tomllib
    except ModuleNotFoundError:  # pragma: no cover - Python 3.10
        import tomli as tomllib

    from kobot.controller.config import MAX_CONFIG_BYTES
    from kobot.controller.safefile import read_regular_file

    path = Path(path)
    try:
        data = tomllib.loads(read_regular_file(path, MAX_CONFIG_BYTES).decode("utf-8"))
    except FileNotFoundError:
        raise ValueError(f"--config {path}: no such file; copy a robot's config here or write a "
                         "swarm.toml with [swarm] key_hex = \"...\"") from None
    except OSError as exc:
        raise ValueError(f"--config {path}: cannot read it ({exc.strerror or exc})") from None
    except (UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise ValueError(f"--config {path}: cannot read it as TOML ({exc})") from None
    swarm = data.get("swarm")
    if not isinstance(swarm, dict) or not isinstance(swarm.get("key_hex"), str):
        raise ValueError(f"--config {path}: needs a [swarm] table with key_hex, the robots' key")
    try:
        key = bytes.fromhex(swarm["key_hex"])
    except ValueError:
        raise ValueError(f"--config {path}: swarm.key_hex is not hex") from None
    try:
        key = check_swarm_key(key)
    except ValueError as exc:
        raise ValueError(f"--config {path}: {exc}") from None
    if len(set(key)) == 1:   # the robots' config refuses such a key too
        raise ValueError(f"--config {path}: swarm.key_hex is one repeated byte, not a secret; "
                         "use the robots' key")
    port = swarm.get("supervision_port")
    if port is not None and (not isinstance(port, int) or not 1024 <= port <= 65535):
        raise ValueError(f"--config {path}: swarm.supervision_port must be 1024..65535")
    return key, port


@dataclass
class RobotView:
    robot_id: int
    address: tuple[str, int]
    status: dict
    received_at: float
    sequence: int
    #: how often this robot came back with a new session (a restart of its `kobot run`)
    restarts: int = 0
    #: the robot answered a signed challenge at ``address`` in this session (else: stale)
    verified: bool = False

    def age_s(self, now: float) -> float:
        return now - self.received_at


@dataclass
class Ack:
    robot_id: int
    ok: bool
    error: str
    body: dict
    attempts: int
    latency_s: float


@dataclass
class SupervisorStats:
    status_received: int = 0
    acks_received: int = 0
    untrusted_status: int = 0     # statuses from an unverified address or session
    challenges_sent: int = 0
    challenges_answered: int = 0
    refused: dict[str, int] = field(default_factory=lambda: dict.fromkeys(sv.REFUSAL_REASONS, 0))


class Supervisor:
    """Discover robots, read their statuses and command them, over one UDP socket."""

    def __init__(self, key: bytes, *, port: int, bind_address: str = "",
                 supervisor_id: int | None = None, clock=time.monotonic,
                 seen_path: str | Path | None = None):
        self._key = check_swarm_key(key)
        self.supervisor_id = secrets.randbits(16) if supervisor_id is None else supervisor_id
        self.robots: dict[int, RobotView] = {}
        # An emulated swarm's ground truth (arena, cue, every robot's pose), when its emulator
        # sends one (`kobot emulate --serve ... --supervision-config`): sender WORLD_SENDER.
        self.world: dict | None = None
        self._world_sequence = -1
        self.stats = SupervisorStats()
        self._clock = clock
        self._sequence = time.time_ns() // 1000
        self._acks: dict[tuple[int, int], tuple[sv.Datagram, tuple]] = {}
        # robot -> (session, highest sequence) of the statuses taken (persisted in seen_path)
        self._seen: dict[int, tuple[int, int]] = {}
        self._seen_dirty = False
        self._seen_saved_at = -math.inf
        self.seen_path = None if seen_path is None else Path(seen_path)
        self._load_seen()
        # robot -> (session, address) that answered a challenge (or a command) in this process
        self._trusted: dict[int, tuple[object, tuple]] = {}
        # robot -> {challenge sequence: (sent at, address, session)}, the last few sent
        self._challenges: dict[int, dict[int, tuple[float, tuple, object]]] = {}
        # robot -> the latest untrusted status (message, address, received at)
        self._untrusted: dict[int, tuple[sv.Datagram, tuple, float]] = {}
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            self._sock.bind((bind_address, port))
        except OSError as exc:
            self._sock.close()
            raise OSError(exc.errno, f"cannot listen on UDP port {port} ({exc.strerror}); is "
                          "another `kobot swarm` running? pass --port") from None

    def close(self) -> None:
        self.save_seen()
        self._sock.close()

    # -- the seen-file
    def _load_seen(self) -> None:
        if self.seen_path is None:
            return
        from kobot.controller.safefile import read_regular_file

        try:
            doc = json.loads(read_regular_file(self.seen_path, 1 << 20))
            for rid, entry in doc["robots"].items():
                session, sequence = entry["session"], entry["sequence"]
                if isinstance(sequence, int) and 0 <= sequence < 2 ** 64 \
                        and 0 <= int(rid) < 2 ** 16:
                    self._seen[int(rid)] = (session, sequence)
        except FileNotFoundError:
            pass
        except (OSError, ValueError, KeyError, TypeError, AttributeError, RecursionError) as exc:
            # a damaged seen-file costs the protection across restarts, never the supervisor;
            # the challenges still guard every robot
            log.warning("%s: cannot read the robots seen before (%s); starting without them",
                        self.seen_path, exc)
            self._seen.clear()

    def save_seen(self) -> None:
        """Write the seen-file (atomically) if anything changed since the last write."""
        if self.seen_path is None or not self._seen_dirty:
            return
        from kobot.controller.persistence import atomic_write_bytes

        doc = {"robots": {str(rid): {"session": session, "sequence": seq}
                          for rid, (session, seq) in sorted(self._seen.items())}}
        try:
            self.seen_path.parent.mkdir(parents=True, exist_ok=True)
            atomic_write_bytes(self.seen_path, (json.dumps(doc) + "\n").encode())
            self._seen_dirty = False
        except OSError as exc:
            log.warning("%s: cannot keep the robots seen (%s)", self.seen_path,
                        exc.strerror or exc)
        self._seen_saved_at = self._clock()

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # -- receiving
    def receive(self, timeout_s: float) -> None:
        """Read what arrives for up to ``timeout_s``, then what is already queued (at most
        ``MAX_DRAIN`` datagrams more), so a caller polling with 0 s is never left behind."""
        deadline = self._clock() + timeout_s
        drained = 0
        while True:
            remaining = deadline - self._clock()
            if remaining > 0:
                self._sock.settimeout(remaining)
            else:
                self._sock.setblocking(False)
                drained += 1
                if drained > MAX_DRAIN:
                    return
            try:
                data, addr = self._sock.recvfrom(sv.MAX_DATAGRAM_BYTES + 1)
            except (TimeoutError, BlockingIOError):
                return
            except OSError:
                continue
            self._take(data, addr)

    def _take(self, data: bytes, addr) -> None:
        try:
            msg = sv.decode(self._key, data)
        except sv.Refused as r:
            self.stats.refused[r.reason] += 1
            return
        if msg.kind == sv.KIND_STATUS:
            if msg.sender == sv.WORLD_SENDER:   # an emulator's ground truth: no robot to verify
                if msg.sequence <= self._world_sequence:
                    self.stats.refused["replayed"] += 1
                    return
                self._world_sequence = msg.sequence
                self.stats.status_received += 1
                self.world = {**msg.body.get("world", {}), "received_at": self._clock()}
                return
            self._take_status(msg, addr)
        elif msg.kind == sv.KIND_ACK and msg.body.get("supervisor") == self.supervisor_id:
            self.stats.acks_received += 1
            key = (msg.sender, msg.body.get("ack"))
            sent = self._challenges.get(msg.sender, {})
            if key[1] in sent and self._clock() - sent[key[1]][0] <= CHALLENGE_TTL_S:
                del self._challenges[msg.sender]
                self.stats.challenges_answered += 1
                self._verified(msg.sender, msg.body.get("session"), addr)
            else:
                self._acks[key] = (msg, addr)
                while len(self._acks) > 4096:    # acks nobody waits for (late, or replayed)
                    self._acks.pop(next(iter(self._acks)))

    def _take_status(self, msg: sv.Datagram, addr) -> None:
        rid, session = msg.sender, msg.body.get("session")
        floor = msg.body.get("command_floor")
        if isinstance(floor, int) and not isinstance(floor, bool) \
                and self._sequence < floor < SEQUENCE_MAX - 2 ** 32:
            # signed by a robot (a replay only says a lower one): our clock is behind the
            # supervisors it forgot, whose sequences it refuses at or below the floor
            self._sequence = floor
        seen = self._seen.get(rid)
        if seen is not None and seen[0] == session and msg.sequence <= seen[1]:
            self.stats.refused["replayed"] += 1     # seen before (by this or an earlier run)
            return
        now = self._clock()
        if self._trusted.get(rid) == (session, addr):
            self.stats.status_received += 1
            self._apply_status(msg, addr, now)
            return
        # a first status, another address or a new session: not trusted until the robot
        # answers a challenge; a verified view is left as it was (it goes stale if the robot
        # is dead), an unverified one shows what was heard, flagged
        self.stats.untrusted_status += 1
        self._untrusted[rid] = (msg, addr, now)
        view = self.robots.get(rid)
        if view is None or not view.verified:
            restarts = 0 if view is None else view.restarts
            self.robots[rid] = RobotView(rid, addr, msg.body, now, msg.sequence, restarts, False)
        self._challenge(rid, session, addr, now)

    def _apply_status(self, msg: sv.Datagram, addr, now: float) -> None:
        rid, session = msg.sender, msg.body.get("session")
        before = self.robots.get(rid)
        restarts = 0 if before is None else before.restarts + (
            before.verified and before.status.get("session") != session)
        self.robots[rid] = RobotView(rid, addr, msg.body, now, msg.sequence, restarts, True)
        self._seen[rid] = (session, msg.sequence)
        self._seen_dirty = True
        if now - self._seen_saved_at >= SEEN_SAVE_S:
            self.save_seen()

    def _challenge(self, rid: int, session, addr, now: float) -> None:
        sent = self._challenges.setdefault(rid, {})
        if any(a == addr and s == session and now - t < CHALLENGE_RETRY_S
               for t, a, s in sent.values()):
            return
        if not isinstance(session, int) or isinstance(session, bool):
            return                                   # nothing a robot would answer
        seq = self._next_sequence()
        data = sv.encode(self._key, sv.KIND_COMMAND, self.supervisor_id, seq,
                         {"robot": rid, "session": session, "op": "ping", "args": {}})
        for old in [q for q, (t, _a, _s) in sent.items() if now - t > CHALLENGE_TTL_S]:
            del sent[old]
        while len(sent) >= 8:
            del sent[next(iter(sent))]
        sent[seq] = (now, addr, session)
        self.stats.challenges_sent += 1
        try:
            self._sock.sendto(data, addr)
        except OSError:
            pass

    def _verified(self, rid: int, session, addr) -> None:
        """The robot answered (signed, echoing a fresh sequence number) from ``addr`` in
        ``session``: trust that pair, and take its latest status if it came from there."""
        self._trusted[rid] = (session, addr)
        heard = self._untrusted.pop(rid, None)
        if heard is not None and heard[1] == addr and heard[0].body.get("session") == session:
            self._apply_status(heard[0], addr, heard[2])
        else:
            view = self.robots.get(rid)
            if view is not None and view.address == addr \
                    and view.status.get("session") == session:
                view.verified = True

    def discover(self, wait_s: float = 2.5, expect: int | None = None) -> dict[int, RobotView]:
        """Listen for statuses for ``wait_s`` (or until ``expect`` robots were heard)."""
        deadline = self._clock() + wait_s
        while self._clock() < deadline:
            self.receive(min(0.2, max(0.0, deadline - self._clock())))
            if expect is not None and sum(v.verified for v in self.robots.values()) >= expect:
                break
        return self.robots

    def is_stale(self, robot_id: int, stale_s: float = DEFAULT_STALE_S) -> bool:
        """No status from the robot's verified address for ``stale_s``, or never verified."""
        view = self.robots.get(robot_id)
        return view is None or not view.verified or view.age_s(self._clock()) > stale_s

    # -- commanding
    def _next_sequence(self) -> int:
        self._sequence += 1
        return self._sequence

    def command(self, robot_ids, op: str, args: dict | None = None, *,
                retries: int | None = None, retry_s: float = RETRY_S,
                timeout_s: float | None = None) -> dict[int, Ack | None]:
        """Send ``op`` to each robot and wait for its ack, re-sending the same datagram every
        ``retry_s`` (the robot answers a duplicate without acting twice) until every robot
        acknowledged, ``timeout_s`` passed (default ``STOP_TIMEOUT_S`` for ``stop``, else
        ``COMMAND_TIMEOUT_S``) or ``retries`` re-sends were made. A flood that drops datagrams
        on the way costs retries, not the command. None for a robot that never answered."""
        if timeout_s is None:
            timeout_s = STOP_TIMEOUT_S if op == "stop" else COMMAND_TIMEOUT_S
        give_up = self._clock() + timeout_s
        pending: dict[int, tuple[bytes, int, float]] = {}
        results: dict[int, Ack | None] = {}
        for rid in robot_ids:
            view = self.robots.get(rid)
            if view is None:
                results[rid] = None
                continue
            seq = self._next_sequence()
            data = sv.encode(self._key, sv.KIND_COMMAND, self.supervisor_id, seq,
                             {"robot": rid, "session": view.status.get("session"), "op": op,
                              "args": args or {}})
            pending[rid] = (data, seq, self._clock())
        attempt = 0
        while pending and (retries is None or attempt <= retries):
            attempt += 1
            for rid, (data, _seq, _t0) in pending.items():
                try:
                    self._sock.sendto(data, self.robots[rid].address)
                except OSError:
                    pass
            deadline = min(self._clock() + retry_s, give_up)
            while pending and self._clock() < deadline:
                self.receive(min(0.05, max(0.0, deadline - self._clock())))
                for rid in list(pending):
                    data, seq, t0 = pending[rid]
                    got = self._acks.pop((rid, seq), None)
                    if got is not None:
                        msg, addr = got
                        # a signed ack of a fresh command: the robot is alive there
                        self._verified(rid, msg.body.get("session"), addr)
                        results[rid] = Ack(rid, bool(msg.body.get("ok")),
                                           str(msg.body.get("error", "")), msg.body, attempt,
                                           self._clock() - t0)
                        del pending[rid]
            if self._clock() >= give_up:
                break
        for rid in pending:
            results[rid] = None
        return results

    def fetch_file(self, robot_id: int, name: str, *, retries: int | None = None,
                   retry_s: float = RETRY_S) -> bytes | None:
        """A whole file of a robot (log, state, config) in chunks; None when it has none."""
        out = bytearray()
        while True:
            ack = self.command([robot_id], "fetch", {"file": name, "offset": len(out)},
                               retries=retries, retry_s=retry_s)[robot_id]
            if ack is None:
                raise TimeoutError(f"robot {robot_id} stopped answering while sending its {name}")
            if not ack.ok:
                raise RuntimeError(f"robot {robot_id} refused to send its {name}: {ack.error}")
            if ack.body.get("missing"):
                return None
            out += base64.b64decode(ack.body.get("data", ""))
            if ack.body.get("eof"):
                return bytes(out)

    def collect_file(self, robot_id: int, name: str, dest: Path, *, resume: bool = True,
                     attempts: int = 3, on_bytes=None) -> dict | None:
        """Fetch a robot's file into ``dest`` over its TCP stream (kobot.controller.transfer),
        checked by the robot's signed SHA-256; None when the robot has no such file.

        The bytes go to ``dest.part`` first and ``dest`` appears only once the hash matched.
        With ``resume`` (the log, which a robot only appends to), what an interrupted collect
        left in ``dest.part``, or an earlier collect's ``dest``, is kept and only the rest is
        fetched; a hash that does not match then means the file changed: it is fetched again
        from 0. A robot whose controller predates the stream is read in signed chunks.
        Returns {"bytes", "received", "resumed_from", "sha256", "method", "refetched"}."""
        from kobot.controller.transfer import TransferError, receive

        dest = Path(dest)
        part = dest.with_name(dest.name + ".part")
        if not resume:
            part.unlink(missing_ok=True)
        elif not part.exists() and dest.exists():
            shutil.copyfile(dest, part)
        refetched = False
        last_error = "no attempt"
        for _attempt in range(attempts):
            held = part.stat().st_size if part.exists() else 0
            ack = self.command([robot_id], "fetch", {"file": name, "offset": held,
                                                     "stream": True})[robot_id]
            if ack is None:
                raise TimeoutError(f"robot {robot_id} did not answer the fetch of its {name}")
            if not ack.ok:
                raise RuntimeError(f"robot {robot_id} refused to send its {name}: {ack.error}")
            if ack.body.get("missing"):
                part.unlink(missing_ok=True)
                return None
            if "ticket" not in ack.body:       # an older robot: signed chunks over UDP
                blob = self.fetch_file(robot_id, name)
                if blob is None:
                    return None
                dest.write_bytes(blob)
                part.unlink(missing_ok=True)
                return {"bytes": len(blob), "received": len(blob), "resumed_from": 0,
                        "sha256": hashlib.sha256(blob).hexdigest(), "method": "chunks",
                        "refetched": False}
            offset = int(ack.body["offset"])
            digest = hashlib.sha256()
            with open(part, "a+b") as out:
                out.truncate(offset)      # the robot's file is shorter: it was rewritten
                out.seek(0)
                left = offset
                while left > 0:
                    block = out.read(min(1 << 20, left))
                    digest.update(block)
                    left -= len(block)
                out.seek(offset)
                try:
                    sha = receive(self._key, self.robots[robot_id].address[0], ack.body, out,
                                  held_digest=digest, on_bytes=on_bytes)
                except TransferError as exc:
                    last_error = str(exc)
                    if "SHA-256" in last_error and offset > 0:
                        out.truncate(0)   # what was held is not the robot's file any more
                        refetched = True
                    continue
                except OSError as exc:
                    last_error = exc.strerror or str(exc)
                    continue
            os.replace(part, dest)
            return {"bytes": int(ack.body["size"]), "received": int(ack.body["size"]) - offset,
                    "resumed_from": offset, "sha256": sha, "method": "stream",
                    "refetched": refetched}
        raise TimeoutError(f"robot {robot_id}: the transfer of its {name} failed {attempts} "
                           f"times ({last_error}); run collect again to continue")
