"""The flashed images as a swarm robot's boards (``--boards elf``): the adapters give the
EmulatedSwarm the calls it makes on image boards (LLC ``control_tick``, returning the tracks'
speeds from the native library's motor/track model; RnB ``scan``/``emitting``/
``provisioned_id``) and feed the world into the modelled hardware:

- encoders: the TIM2/TIM3 encoder-mode counters follow the world's track travel;
- floor: the ADC1 inputs follow the world's floor intensity under each sensor;
- ToF: each VL6180X's target is the world's range in its sector (none: no target);
- IR: a robot's emitter envelope (its TIM1 carrier switching, taken from the image) reaches the
  receivers of the sectors in which the world says another robot sees it, one control tick
  (20 ms) later, through a TSOP-like receiver (output low while the carrier is present, both
  edges delayed by 7 carrier periods). The image plays its ID bursts and its IR data frames
  (docs/design/ir-link.md) through the same envelope; with a symbol error rate
  (FaultConfig.ir_symbol_error_rate) each mark reaching a receiver moves one unit T (300 us)
  early or late with that probability (here on every mark, ID bursts included).

Each board has its own lock: a bridge thread's I2C transaction and the swarm's stepping never run
the same chip at once.
"""

from __future__ import annotations

import threading

import numpy as np

from kobot.emulator.stm32.boards import ElfLlcBoard, ElfRnbBoard
from kobot.emulator.stm32.cortex import TQ_HZ

TSOP_DELAY_S = 7 / 40_000
TSOP_TQ = round(TSOP_DELAY_S * TQ_HZ)
TICK_S = 0.02
TICK_TQ = round(TICK_S * TQ_HZ)
LINE_CODE_T_S = 12 / 40_000  # firmware/rnb/core/rnb_ir.h RNB_IR_T_US
LINE_CODE_T_TQ = round(LINE_CODE_T_S * TQ_HZ)


class _Locked:
    def __init__(self, board) -> None:
        self.board = board
        self.lock = threading.RLock()
        self.answering = True

    def start_write(self):
        with self.lock:
            self.board.start_write()

    def rx(self, b):
        with self.lock:
            self.board.rx(b)

    def rx_many(self, data):
        with self.lock:
            self.board.rx_many(data)

    def start_read(self):
        with self.lock:
            self.board.start_read()

    def tx(self):
        with self.lock:
            return self.board.tx()

    def tx_many(self, n):
        with self.lock:
            return self.board.tx_many(n)

    def stop(self):
        with self.lock:
            self.board.stop()

    # faults (emulator/faults.py's FaultInjector): the same calls as on the core boards
    def power_cycle(self, cause: str = "power_on") -> None:
        with self.lock:
            self.board.power_cycle(cause)

    def i2c_lockup(self) -> None:
        with self.lock:
            self.board.i2c_lockup()


class _StalledSides:
    """``stalled[side] = on`` as on the core boards: the track's motor model holds it."""

    def __init__(self, board) -> None:
        self.board, self._on = board, [False, False]

    def __getitem__(self, side: int) -> bool:
        return self._on[side]

    def __setitem__(self, side: int, on: bool) -> None:
        self._on[side] = bool(on)
        self.board.set_stalled(side, bool(on))

    def __iter__(self):
        return iter(list(self._on))


class SwarmLlc(_Locked):
    def __init__(self, board: ElfLlcBoard) -> None:
        super().__init__(board)
        self.encoder_stuck = board.encoder_stuck  # the image's encoder counter holds
        self.stalled = _StalledSides(board)

    @property
    def noise_burst_ticks(self) -> int:
        return self.board.noise_burst_ticks

    @noise_burst_ticks.setter
    def noise_burst_ticks(self, ticks: int) -> None:
        with self.lock:
            self.board.noise_burst_ticks = ticks

    def control_tick(self, track_travel_m, floor_intensity, dt_ms=20):
        with self.lock:
            return self.board.control_tick(track_travel_m, floor_intensity, dt_ms)


class SwarmRnb(_Locked):
    def __init__(self, board: ElfRnbBoard, robot_id: int) -> None:
        super().__init__(board)
        self._robot_id = robot_id
        self.last_tick_envelope: list[tuple[float, bool]] = []  # seconds into the last tick
        self.world_envelope: list[tuple[int, bool]] = []  # the same edges, world time in TQ
        self._ticks = 0  # the swarm steps every image once per tick: the world clock, in ticks
        self._pending: list[tuple[int, bool]] = []  # pending_envelope(), until the scan
        board.chip.tim[1].envelope_trace.clear()
        self.dead_sensors = board.dead_sensors  # VL6180X parts that stop answering
        self.symbol_error_rate = 0.0
        self.rng = np.random.Generator(np.random.PCG64(robot_id))

    def set_ir_symbol_error_rate(self, rate: float, seed: int) -> None:
        """Per mark reaching this board's receivers: the probability it moves one T."""
        self.symbol_error_rate = float(rate)
        self.rng = np.random.Generator(np.random.PCG64(seed))

    def _heard(self, envelope):
        """A peer's envelope as this board's receivers see it: with the symbol error rate, a
        mark (its on edge and the off edge after it) moves one T early or late."""
        if self.symbol_error_rate <= 0:
            return envelope
        out, shift = [], 0
        for t, on in envelope:
            if on:
                shift = 0
                if self.rng.random() < self.symbol_error_rate:
                    shift = LINE_CODE_T_TQ if self.rng.random() < 0.5 else -LINE_CODE_T_TQ
            out.append((t + shift, on))
        return out

    @property
    def provisioned_id(self) -> int:
        """The ID the swarm gave this robot (told to the image over I2C at boot)."""
        return self._robot_id

    @property
    def emitting(self) -> bool:
        return self.board.emitting()

    def pending_envelope(self) -> list[tuple[int, bool]]:
        """What the image emitted since its last scan (during the Pi's transactions), in world
        time as the next :meth:`scan` will count it; taken out of the trace, so that scan's
        :attr:`world_envelope` is what the image emits in the tick itself."""
        with self.lock:
            m = self.board.chip.m
            trace = self.board.chip.tim[1].envelope_trace
            lead = m.t - (self._ticks + 1) * TICK_TQ
            out = [(t - lead, on) for t, on in trace]
            trace.clear()
            self._pending = out
            return out

    def scan(self, ranges_m, classes, other_ids, pending: dict) -> None:
        """Run the image 20 ms with each sector's ToF target at the world's range (class 0:
        none). Each sector that sees a robot (class 2) hears that robot's emitter envelope
        one tick (20 ms) and the TSOP's delay after the robot emitted it: here, before the
        run, what the robot emitted during its transactions before this tick (``pending``:
        robot ID -> its :meth:`pending_envelope`); after every robot's scan, with
        :meth:`hear`, what it emitted in the tick (its :attr:`world_envelope`). Every pair of
        robots is treated alike whatever the order in which their images run, so they can run
        in any order or at once (kobot.emulator.stm32.swarm_workers).

        Times cross between images as world time: each image's clock runs ahead of the world's
        by the time its I2C transactions took between scans, so an edge is taken back to world
        time with its sender's lead and forward with the receiver's (as at this tick's start).
        An envelope therefore arrives whole even when the Pi's transactions fall in the middle
        of a data frame, and what the image emits during a transaction is kept too."""
        with self.lock:
            b = self.board
            m = b.chip.m
            b.set_ranges_mm([r * 1000.0 if c != 0 else None for r, c in zip(ranges_m, classes)])
            self._ticks += 1
            lead = m.t - self._ticks * TICK_TQ  # this image's clock minus the world's
            self._hearing = (classes, other_ids, lead)
            self._schedule(pending, classes, other_ids, lead)
            trace = b.chip.tim[1].envelope_trace
            b.chip.run_for(0.02)
            self.world_envelope = [(t - lead, on) for t, on in trace]
            # everything emitted since the last scan, transactions in between included
            self.last_tick_envelope = [(w / TQ_HZ - (self._ticks - 1) * TICK_S, on)
                                       for w, on in self._pending + self.world_envelope]
            self._pending = []
            trace.clear()

    _hearing = None

    def hear(self, envelopes: dict) -> None:
        """After every robot's :meth:`scan` of a tick: in each sector that saw a robot then,
        that robot's envelope of the tick (``envelopes``: robot ID -> world_envelope)."""
        if self._hearing is None:
            return
        classes, other_ids, lead = self._hearing
        self._hearing = None
        with self.lock:
            self._schedule(envelopes, classes, other_ids, lead)

    def _schedule(self, envelopes: dict, classes, other_ids, lead: int) -> None:
        b = self.board
        m = b.chip.m
        for k, (cls, rid) in enumerate(zip(classes, other_ids)):
            envelope = envelopes.get(rid) if cls == 2 and rid != self._robot_id else None
            if not envelope:
                continue
            inp = b.receivers[k]
            for w, on in self._heard(envelope):
                t = max(w + TICK_TQ + TSOP_TQ + lead, m.t)
                m.schedule(t, lambda _i=inp, _on=on: _i.set(0 if _on else 1))


def make_elf_boards(seed: int, robot_id: int):
    """The LLC and RnB images for one robot, booted, the RnB told its robot ID over I2C (as
    ``kobot rnb set-id`` does)."""
    from kobot.protocol.client import RnbClient
    from kobot.protocol.generated import rnb_map
    from kobot.protocol.transport import InProcessTransport

    llc = ElfLlcBoard(seed=seed)
    rnb = ElfRnbBoard(seed=seed)
    for board in (llc, rnb):  # boot until the I2C slave answers (the RnB first wakes its sensors)
        for _ in range(100):
            board.chip.run_for(0.01)
            if board.chip.i2c[1].cr1 & 1:
                break
    client = RnbClient(InProcessTransport({rnb_map.I2C_ADDRESS: rnb}))
    client.identify()
    client.configure(robot_id=robot_id)
    return SwarmLlc(llc), SwarmRnb(rnb, robot_id)
