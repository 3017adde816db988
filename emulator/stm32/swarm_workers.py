"""A swarm's flashed images on several cores (``--boards elf`` with ``elf_workers`` > 1).

Each worker process owns some robots' two images (their :class:`SwarmLlc` and
:class:`SwarmRnb`, booted in the worker) and runs their 20 ms ticks; the swarm's process keeps
the world, the controllers and the virtual buses, and reaches the boards through
:class:`RemoteLlc` / :class:`RemoteRnb`, which give the swarm, its buses and its fault injector
the calls the in-process boards take. Per tick the swarm sends each worker its robots' inputs
(track travel, floor intensities, sector ranges, classes and the IDs seen) and the emitter
envelopes of the robots they see as the tick began, and gets back each robot's track motion and
new envelope; the robots couple through nothing else, so the workers run their ticks at once and
the run is the in-process run byte for byte (the images run in the same order per robot, from
the same inputs). A bus transaction from a controller is one round trip per board call, or one
for a whole [write, read] (``transfer``, the virtual bus's fast path); the controllers of an
emulated run may make theirs from threads at once (kobot.emulator.emulated_run), each worker
answering one request at a time.

The workers are fresh interpreters (``python -m kobot.emulator.stm32.swarm_workers FD``, on one
end of a socket pair: nothing of the parent's threads, locks or main module is copied), ignore
SIGINT (Ctrl-C stops the run through the parent, which then still talks to its
boards to stop the motors and save), ask Linux to kill them when the parent dies, and exit when
their pipe closes. A worker that dies, or a board call that fails with anything but the OSError
a bus gives, ends the run with :class:`ElfWorkerError`, one line naming the worker and its
robots.
"""

from __future__ import annotations

import ctypes
import os
import signal
import socket
import subprocess
import sys
import threading
from multiprocessing.connection import Connection

#: how long closing the pool waits for each worker to exit before it kills it (wall seconds)
CLOSE_GRACE_S = 5.0


class ElfWorkerError(RuntimeError):
    """A worker process of a split image swarm died or its boards failed (one line)."""


def default_workers(n_robots: int) -> int:
    """Worker processes for ``n_robots`` robots of flashed images: the cores this process may
    run on, never more than the robots."""
    try:
        cores = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        cores = os.cpu_count() or 1
    return max(1, min(cores, n_robots))


# ------------------------------------------------------------------------------ worker side
def _die_with_parent() -> None:
    """Linux: SIGKILL this process when its parent thread exits (prctl PR_SET_PDEATHSIG)."""
    if not sys.platform.startswith("linux"):
        return
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, signal.SIGKILL, 0, 0, 0)  # PR_SET_PDEATHSIG = 1
    except (OSError, AttributeError):
        pass


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def _transfer(board, write: bytes, n_read: int):
    """The virtual bus's general path for [write] or [write, read] on one slave (start_write,
    the bytes, [start_read, the read], stop): (bytes read, the OSError that ended it or None)."""
    data = b""
    try:
        board.start_write()
        board.rx_many(write)
        if n_read:
            board.start_read()
            data = board.tx_many(n_read)
        board.stop()
    except OSError as exc:
        return data, exc
    return data, None


def _serve(conn, specs) -> None:
    import time

    from kobot.emulator.stm32.swarm_boards import make_elf_boards

    boards = {}
    for index, seed, robot_id in specs:
        boards[index] = make_elf_boards(seed, robot_id)
    conn.send(("ok", None))
    while True:
        try:
            msg = conn.recv()
        except (EOFError, OSError):
            return  # the parent is gone
        op = msg[0]
        try:
            if op == "pending":
                conn.send(("ok", [(index, boards[index][1].pending_envelope())
                                  for index in msg[1]]))
            elif op == "tick":
                rows, pending = msg[1], msg[2]
                out = []
                for index, travel, floors, _r, _c, _o in rows:
                    v_left, v_right = boards[index][0].control_tick(travel, floors, 20)
                    out.append([index, v_left, v_right, None])
                for k, (index, _t, _f, ranges, classes, others) in enumerate(rows):
                    rnb = boards[index][1]
                    rnb.scan(ranges, classes, others, pending)
                    out[k][3] = rnb.world_envelope
                conn.send(("ok", out))
            elif op == "hear":  # no answer: the parent goes on, the next request follows it
                for index, envelopes in msg[1]:
                    boards[index][1].hear(envelopes)
            elif op == "transfer":
                _, index, which, write, n_read = msg
                conn.send(("ok", _transfer(boards[index][which], write, n_read)))
            elif op == "call":
                _, index, which, name, args = msg
                target = boards[index][which]
                for part in name.split("."):
                    target = getattr(target, part)
                try:
                    result = target(*args)
                except OSError as exc:  # what a bus call gives: raised again in the parent
                    conn.send(("raise", exc))
                    continue
                conn.send(("ok", result))
            elif op == "setitem":
                _, index, which, name, key, value = msg
                getattr(boards[index][which], name)[key] = value
                conn.send(("ok", None))
            elif op == "setattr":
                _, index, which, name, value = msg
                setattr(boards[index][which], name, value)
                conn.send(("ok", None))
            elif op == "getattr":
                _, index, which, name = msg
                conn.send(("ok", getattr(boards[index][which], name)))
            elif op == "close":
                conn.send(("ok", time.process_time()))
                return
            else:
                conn.send(("fail", f"unknown request {op!r}"))
        except Exception as exc:  # noqa: BLE001 - reported to the parent in one line
            conn.send(("fail", _one_line(exc)))


def worker_main(fd: int, parent_pid: int | None = None) -> None:
    """A worker process on socket ``fd``: boot the robots the parent names first ((index, seed,
    robot_id) each), then serve its requests until it says close or the socket closes."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _die_with_parent()
    conn = Connection(fd)
    if parent_pid is not None and os.getppid() != parent_pid:
        return  # the parent died before the death signal was set
    try:
        specs = conn.recv()
    except (EOFError, OSError):
        return
    try:
        _serve(conn, specs)
    except Exception as exc:  # noqa: BLE001 - a boot failure: said in one line
        try:
            conn.send(("fail", _one_line(exc)))
        except OSError:
            pass
    finally:
        conn.close()


# ------------------------------------------------------------------------------ parent side
class _all:
    """Hold every lock of a list (in order)."""

    def __init__(self, locks) -> None:
        self.locks = locks

    def __enter__(self):
        for lock in self.locks:
            lock.acquire()

    def __exit__(self, *exc) -> None:
        for lock in reversed(self.locks):
            lock.release()


class ElfWorkerPool:
    """``n_workers`` processes owning the images of the robots ``specs`` ((index, seed,
    robot_id) each, in robot order); robot ``index`` belongs to worker ``index % n_workers``."""

    def __init__(self, n_workers: int, specs: list[tuple[int, int, int]]) -> None:
        self.n_workers = n_workers
        self.owner = {index: index % n_workers for index, _, _ in specs}
        self.ids = {index: robot_id for index, _, robot_id in specs}
        self.dirty: set[int] = set()  # robot indices whose RnB had a request since its tick
        self.robots = [[s for s in specs if self.owner[s[0]] == w] for w in range(n_workers)]
        self.procs, self.conns = [], []
        self.locks = [threading.Lock() for _ in range(n_workers)]
        self.worker_cpu_s = 0.0
        self._closed = False
        try:
            for w in range(n_workers):
                self._start(w)
            for w in range(n_workers):
                self._reply(w)
        except BaseException:
            self.close(wait=False)
            raise

    def _start(self, w: int) -> None:
        """A fresh interpreter (``python -m`` this module: nothing of this process is copied or
        imported again, whatever its main module) on one end of a socket pair."""
        ours, theirs = socket.socketpair()
        try:
            p = subprocess.Popen([sys.executable, "-m", __name__, str(theirs.fileno()),
                                  str(os.getpid())],
                                 pass_fds=(theirs.fileno(),), stdin=subprocess.DEVNULL)
        finally:
            theirs.close()
        self.procs.append(p)
        conn = Connection(ours.detach())
        self.conns.append(conn)
        conn.send(self.robots[w])

    def _describe(self, w: int) -> str:
        indices = ", ".join(str(s[0]) for s in self.robots[w])
        return f"elf board worker {w} (pid {self.procs[w].pid}, robot indices {indices})"

    def pids(self) -> list[int]:
        return [p.pid for p in self.procs]

    def _reply(self, w: int):
        try:
            status, value = self.conns[w].recv()
        except (EOFError, OSError):
            p = self.procs[w]
            try:
                code = p.wait(1.0)
            except subprocess.TimeoutExpired:
                code = None
            how = (f"killed by signal {-code}" if code is not None and code < 0 else
                   f"exit code {code}" if code is not None else "no reply")
            self._fail()
            raise ElfWorkerError(f"{self._describe(w)} died ({how})") from None
        if status == "ok":
            return value
        if status == "raise":
            raise value
        self._fail()
        raise ElfWorkerError(f"{self._describe(w)}: {value}")

    def _fail(self) -> None:
        """After a worker failed: the others are stopped too (the run cannot go on)."""
        self.close(wait=False)

    def request(self, index: int, *msg):
        """One request to the worker owning robot ``index``; its answer."""
        w = self.owner[index]
        if self._closed:
            raise ElfWorkerError(f"{self._describe(w)}: the workers were stopped")
        with self.locks[w]:  # one request and its answer at a time per worker (threads)
            try:
                self.conns[w].send(msg)
            except OSError:
                pass  # it died: its pipe says how
            return self._reply(w)

    def tick(self, rows: list) -> list:
        """One 20 ms tick of every robot: ``rows`` per robot (index, travel, floors, ranges,
        classes, IDs seen), in robot order; each worker runs its robots' images at once with
        the others. Then each worker is sent, without waiting for an answer, the envelopes its
        robots hear (SwarmRnb.hear), which it takes before any later request. Returns (index,
        v_left, v_right, envelope) per robot, in robot order."""
        if self._closed:
            raise ElfWorkerError("elf board workers: the workers were stopped")
        per = [[] for _ in range(self.n_workers)]
        for row in rows:
            per[self.owner[row[0]]].append(row)
        with _all(self.locks):
            return self._tick(per, rows)

    def _tick(self, per: list, rows: list) -> list:
        sent = [w for w, mine in enumerate(per) if mine]
        pending = self._pending()
        for w in sent:
            heard = {rid: pending[rid] for row in per[w] for cls, rid in zip(row[4], row[5])
                     if cls == 2 and rid in pending}
            try:
                self.conns[w].send(("tick", per[w], heard))
            except OSError:
                pass  # it died: its reply says how
        out = []
        for w in sent:
            out.extend(self._reply(w))
        out.sort(key=lambda r: r[0])
        self._hear(per, rows, out)
        return out

    def _pending(self) -> dict:
        """Robot ID -> what its RnB emitted during transactions since its last tick (asked of
        the workers whose RnBs had requests since then; the others emitted nothing)."""
        dirty, self.dirty = self.dirty, set()
        asked = []
        for w in range(self.n_workers):
            mine = sorted(i for i in dirty if self.owner[i] == w)
            if mine:
                try:
                    self.conns[w].send(("pending", mine))
                except OSError:
                    pass  # it died: its reply says how
                asked.append(w)
        out = {}
        for w in asked:
            for index, envelope in self._reply(w):
                if envelope:
                    out[self.ids[index]] = envelope
        return out

    def _hear(self, per: list, rows: list, out: list) -> None:
        envelope_of = {}  # robot ID -> this tick's envelope
        for row, r in zip(rows, out):
            envelope_of[self.ids[row[0]]] = r[3]
        for w, mine in enumerate(per):
            msg = []
            for row in mine:
                heard = {rid: envelope_of[rid] for cls, rid in zip(row[4], row[5])
                         if cls == 2 and rid in envelope_of and envelope_of[rid]}
                msg.append((row[0], heard))
            if msg:
                try:
                    self.conns[w].send(("hear", msg))
                except OSError:
                    pass  # it died: its next reply says how

    def close(self, wait: bool = True) -> None:
        """Stop every worker (each says its CPU time when it can), then reap them."""
        if self._closed:
            return
        self._closed = True
        for w, conn in enumerate(self.conns):
            if wait and self.procs[w].poll() is None:
                try:
                    conn.send(("close",))
                    if conn.poll(CLOSE_GRACE_S):
                        status, value = conn.recv()
                        if status == "ok":
                            self.worker_cpu_s += value
                except (EOFError, OSError):
                    pass
            conn.close()
        for p in self.procs:
            try:
                p.wait(CLOSE_GRACE_S if wait else 0.5)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()


class _RemoteItems:
    """``board.name[key] = value`` on a remote board (encoder_stuck, stalled)."""

    def __init__(self, remote, name: str, n: int) -> None:
        self._remote, self._name = remote, name
        self._values = [False] * n

    def __getitem__(self, key):
        return self._values[key]

    def __setitem__(self, key, value) -> None:
        self._values[key] = value
        self._remote._pool.request(self._remote._index, "setitem", self._remote._index,
                                   self._remote._which, self._name, key, value)

    def __iter__(self):
        return iter(list(self._values))


class _RemoteSensors:
    """``rnb.dead_sensors.add(k)`` / ``discard(k)`` on a remote RnB."""

    def __init__(self, remote) -> None:
        self._remote = remote
        self._dead: set[int] = set()

    def add(self, k: int) -> None:
        self._dead.add(k)
        self._remote._call("dead_sensors.add", k)

    def discard(self, k: int) -> None:
        self._dead.discard(k)
        self._remote._call("dead_sensors.discard", k)

    def __contains__(self, k) -> bool:
        return k in self._dead

    def __iter__(self):
        return iter(sorted(self._dead))


class _Remote:
    """The slave interface and the fault calls of one board in a worker."""

    def __init__(self, pool: ElfWorkerPool, index: int, which: int) -> None:
        self._pool, self._index, self._which = pool, index, which
        self.answering = True  # read by the virtual bus, set by the fault injector

    def _call(self, name: str, *args):
        if self._which == 1:
            self._pool.dirty.add(self._index)
        return self._pool.request(self._index, "call", self._index, self._which, name, args)

    # the slave interface (emulator/board_base.py), and the virtual bus's whole-transaction call
    def start_write(self):
        self._call("start_write")

    def rx(self, b):
        self._call("rx", b)

    def rx_many(self, data):
        self._call("rx_many", bytes(data))

    def start_read(self):
        self._call("start_read")

    def tx(self):
        return self._call("tx")

    def tx_many(self, n):
        return self._call("tx_many", n)

    def stop(self):
        self._call("stop")

    def transfer(self, write_buf, n_write: int, read_buf, n_read: int) -> None:
        """[write ``n_write`` bytes of ``write_buf``] then, with ``n_read``, [read into
        ``read_buf``]: the general path's calls in the worker, in one round trip."""
        if self._which == 1:
            self._pool.dirty.add(self._index)
        data, exc = self._pool.request(self._index, "transfer", self._index, self._which,
                                       ctypes.string_at(write_buf, n_write), n_read)
        if data:
            ctypes.memmove(read_buf, data, len(data))
        if exc is not None:
            raise exc

    # faults
    def power_cycle(self, cause: str = "power_on") -> None:
        self._call("power_cycle", cause)

    def i2c_lockup(self) -> None:
        self._call("i2c_lockup")


class RemoteLlc(_Remote):
    def __init__(self, pool: ElfWorkerPool, index: int) -> None:
        super().__init__(pool, index, 0)
        self.encoder_stuck = _RemoteItems(self, "encoder_stuck", 2)
        self.stalled = _RemoteItems(self, "stalled", 2)

    @property
    def noise_burst_ticks(self) -> int:
        return self._pool.request(self._index, "getattr", self._index, 0, "noise_burst_ticks")

    @noise_burst_ticks.setter
    def noise_burst_ticks(self, ticks: int) -> None:
        self._pool.request(self._index, "setattr", self._index, 0, "noise_burst_ticks", ticks)


class RemoteRnb(_Remote):
    def __init__(self, pool: ElfWorkerPool, index: int, robot_id: int) -> None:
        super().__init__(pool, index, 1)
        self._robot_id = robot_id
        self.dead_sensors = _RemoteSensors(self)
        self.world_envelope: list[tuple[int, bool]] = []  # as of the last tick

    @property
    def provisioned_id(self) -> int:
        return self._robot_id

    @property
    def emitting(self) -> bool:
        return self._pool.request(self._index, "getattr", self._index, 1, "emitting")

    def set_ir_symbol_error_rate(self, rate: float, seed: int) -> None:
        self._call("set_ir_symbol_error_rate", rate, seed)


if __name__ == "__main__":
    worker_main(int(sys.argv[1]), int(sys.argv[2]) if len(sys.argv) > 2 else None)
