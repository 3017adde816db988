"""SRLA's Q-table exchange over the RnB board's infrared link (issue 26, item 3): the robot's
``sharing = "ir"``, beside the UDP link of kobot.controller.comms (``sharing = "wifi"``, the
default).

:class:`IrTableLink` has the two calls the control loop makes on its link (``share_with`` every
cycle of an exchange, ``poll`` otherwise), so RobotController runs it unchanged. It talks to the
board through the generated client's IR outbox and inbox (``RnbClient.ir_send``,
``read_ir_inbox``, ``ir_consume``; registers in docs/design/ir-link.md, section 6); the frames,
their MAC and the table's encoding are kobot.controller.irlink's.

An exchange, on the same meeting rule as over Wi-Fi (srla.may_merge):

- when a wait with a partner starts, the robot encodes its table once (8-bit codes, dense or
  only the visited entries) behind a one-byte header naming the partner it waits with, cuts it
  into frames (``irlink.fragment``) and sends them in turn, one whenever the board's outbox is
  free (status ``ir_tx_busy`` clear), over and over until the partner acknowledges it;
- it collects the partner's frames (MAC checked here: the key never crosses the bus); when the
  partner's whole table has arrived and its header says it waits with this robot, it merges it
  (entry-wise max) and acknowledges it with a short frame, again for every copy that still comes;
- the exchange is complete when both tables are across. When the wait ends first (the control
  loop stops calling ``share_with``), the exchange is dropped and counted; a table that had
  arrived stays merged.

Counters (``IrLinkStats``): ``ir_tables_sent`` (own tables the partner acknowledged),
``ir_tables_received`` (partner tables merged), ``ir_frames_failed`` (frames the board heard
broken: its err_ir_crc and err_ir_collision counters over the run; plus frames refused here: bad
MAC, malformed, not a fragment of a table), and the exchanges begun, completed, dropped and
unanswered (the partner never sent a frame of an exchange with this robot: it was not waiting with
it, so there was no exchange to drop).
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import asdict, dataclass

import numpy as np

from kobot.controller import irlink
from kobot.controller.config import SHARINGS, check_swarm_key
from kobot.controller.robot import DEFAULT_SHARE_WINDOW_S

log = logging.getLogger(__name__)

#: frame types beyond irlink.TYPE_Q_TABLE (1): an acknowledgement, payload [to, table tag]
TYPE_Q_TABLE_ACK = 2
#: bytes in front of the encoded table: the robot the sender waits with, and the table's tag
#: (1..255, new for every exchange), which the acknowledgement repeats
TABLE_HEADER_BYTES = 2
_IR_TX_BUSY = 1 << 13          # rnb telemetry status bit (protocol/rnb.toml, ir_tx_busy)
_MAX_INBOX_READS = 4           # the board queues 4 received frames
#: how long after a wait starts the control loop keeps calling share_with: over Wi-Fi a few
#: datagrams' time; over IR the whole wait (the exchange ends with it, dropped if unfinished)
SHARE_WINDOW_S = {"wifi": DEFAULT_SHARE_WINDOW_S, "ir": math.inf}


def check_sharing(value: str, where: str = "sharing") -> str:
    if value not in SHARINGS:
        raise ValueError(f"{where} must be one of {', '.join(SHARINGS)}, got {value!r}")
    return value


def table_message(q: np.ndarray, partner_id: int, tag: int) -> bytes:
    """What a robot sends in an exchange: the partner it waits with, the table's tag, then its
    encoded table."""
    return bytes([partner_id & 0xFF, tag & 0xFF]) + irlink.encode_q_table(q)


@dataclass
class IrLinkStats:
    ir_tables_sent: int = 0
    ir_tables_received: int = 0
    ir_frames_failed: int = 0
    ir_frames_sent: int = 0
    ir_frames_received: int = 0
    ir_exchanges_started: int = 0
    ir_exchanges_completed: int = 0
    ir_exchanges_dropped: int = 0
    #: waits in which the partner never answered (no frame of its exchange with us): no exchange
    ir_exchanges_unanswered: int = 0

    def as_dict(self) -> dict:
        return asdict(self)


class _Exchange:
    def __init__(self, partner_id: int, message: bytes, tag: int):
        self.partner_id = partner_id
        self.tag = tag                       # names this table in the partner's acknowledgement
        self.frames = irlink.fragment(message)
        self.next_frame = 0
        self.acked = False
        self.parts: dict[int, bytes] = {}
        self.part_count: int | None = None
        self.received_tag: int | None = None  # the tag of the partner's table we merged
        self.ack_due = False
        self.answered = False                 # a frame of the partner's exchange with us came

    @property
    def complete(self) -> bool:
        return self.acked and self.received_tag is not None


class IrTableLink:
    """A robot's Q-table link over its RnB board's IR outbox and inbox (see the module doc)."""

    def __init__(self, rnb, robot_id: int, key: bytes, expected_shape: tuple[int, int],
                 clock=time.monotonic):
        if not 0 <= robot_id <= 254:
            raise ValueError(f"robot_id {robot_id} outside the RnB IDs 0..254")
        self.rnb = rnb
        self.robot_id = robot_id
        self._key = check_swarm_key(key)
        self.expected_shape = tuple(expected_shape)
        self.clock = clock
        self.stats = IrLinkStats()
        self._seq = 0
        self._tag = 0
        self._exchange: _Exchange | None = None
        self._board_errors: tuple[int, int] | None = None

    # ---- the two calls of the control loop
    def share_with(self, q: np.ndarray, partner_id: int, max_age_s: float | None = None) -> int:
        """One control cycle of the exchange with partner_id; returns the entries merged."""
        ex = self._exchange
        if ex is None or ex.partner_id != partner_id:
            self._end_exchange()
            self._tag = self._tag % 255 + 1
            ex = self._exchange = _Exchange(partner_id, table_message(q, partner_id, self._tag),
                                            self._tag)
            self.stats.ir_exchanges_started += 1
            self._count_board_errors()   # the board's counters from here (a baseline the first time)
        changed = self._read_inbox(q)
        if not ex.complete or ex.ack_due:
            self._send_next()
        return changed

    def poll(self) -> None:
        """A cycle outside an exchange: an unfinished exchange is dropped; the inbox is emptied."""
        self._end_exchange()
        self._read_inbox(None)

    def close(self) -> None:
        self._end_exchange()
        self._count_board_errors()

    def ir_summary(self) -> dict:
        """The counters as `kobot run --json` reports them."""
        return self.stats.as_dict()

    # ---- receiving
    def _read_inbox(self, q) -> int:
        changed = 0
        last_tag = None
        for _ in range(_MAX_INBOX_READS):
            box = self.rnb.read_ir_inbox()
            if box.ir_rx_tag == 0 or box.ir_rx_tag == last_tag:
                break
            last_tag = box.ir_rx_tag
            n = min(int(box.ir_rx_len), irlink.MAX_PAYLOAD_BYTES)
            raw = irlink.inbox_frame_bytes(box.ir_rx_sender, box.ir_rx_type, box.ir_rx_seq,
                                           bytes(box.ir_rx_payload[:n]), bytes(box.ir_rx_mac))
            self.rnb.ir_consume(box.ir_rx_tag)
            try:
                frame = irlink.decode_frame(self._key, raw)
            except irlink.FrameRejected as exc:
                self.stats.ir_frames_failed += 1
                log.debug("robot %d: IR frame from %d refused (%s)", self.robot_id,
                          box.ir_rx_sender, exc.reason)
                continue
            self.stats.ir_frames_received += 1
            changed += self._take(frame, q)
        return changed

    def _take(self, frame: irlink.IrFrame, q) -> int:
        ex = self._exchange
        if ex is None or q is None or frame.robot_id != ex.partner_id:
            return 0   # not the robot we wait with (or not waiting): not for us
        if frame.type == TYPE_Q_TABLE_ACK:
            if len(frame.payload) == 2 and frame.payload[0] == self.robot_id \
                    and frame.payload[1] == ex.tag and not ex.acked:
                ex.answered = True
                ex.acked = True
                self.stats.ir_tables_sent += 1
                self._note_complete()
            return 0
        if frame.type != irlink.TYPE_Q_TABLE or len(frame.payload) < irlink.FRAGMENT_BYTES:
            self.stats.ir_frames_failed += 1
            return 0
        index, count = frame.payload[0], frame.payload[1]
        if ex.part_count not in (None, count) or index >= count:
            ex.parts.clear()   # a new table from the partner: start again
        ex.part_count = count
        ex.parts[index] = frame.payload
        if len(ex.parts) < count:
            return 0
        return self._merge(ex, q)

    def _merge(self, ex: _Exchange, q) -> int:
        from kobot.controller.behaviours.srla import may_merge

        parts = list(ex.parts.values())
        ex.parts.clear()
        ex.part_count = None
        try:
            message = irlink.reassemble(parts)
            theirs = irlink.decode_q_table(message[TABLE_HEADER_BYTES:],
                                           expected_shape=self.expected_shape)
        except ValueError:
            self.stats.ir_frames_failed += len(parts)
            return 0
        if not may_merge(self.robot_id, True, ex.partner_id, ex.partner_id, True, message[0]):
            return 0        # the partner waits with another robot
        ex.answered = True
        ex.ack_due = True   # acknowledged for every copy, in case an acknowledgement was lost
        if ex.received_tag is not None:
            return 0        # merged already
        from kobot.controller.behaviours.qtable import merge_q

        ex.received_tag = message[1]
        self.stats.ir_tables_received += 1
        self._note_complete()
        return int(merge_q(q, theirs))

    # ---- sending
    def _send_next(self) -> None:
        ex = self._exchange
        if self.rnb.read_telemetry().status & _IR_TX_BUSY:
            return
        if ex.ack_due:
            ex.ack_due = False
            self._send(TYPE_Q_TABLE_ACK, bytes([ex.partner_id, ex.received_tag]))
            return
        if ex.acked:
            return
        self._send(irlink.TYPE_Q_TABLE, ex.frames[ex.next_frame])
        ex.next_frame = (ex.next_frame + 1) % len(ex.frames)

    def _send(self, msg_type: int, payload: bytes) -> None:
        frame = irlink.IrFrame(self.robot_id, msg_type, self._seq, payload)
        self._seq = (self._seq + 1) % 256
        t, s, p, mac = irlink.outbox_fields(self._key, frame)
        self.rnb.ir_send(t, s, p, mac)
        self.stats.ir_frames_sent += 1

    # ---- bookkeeping
    def _note_complete(self) -> None:
        ex = self._exchange
        if ex is not None and ex.complete:
            self.stats.ir_exchanges_completed += 1

    def _end_exchange(self) -> None:
        ex = self._exchange
        if ex is None:
            return
        if not ex.complete and not ex.answered:
            self.stats.ir_exchanges_unanswered += 1   # the partner was not waiting with us
        elif not ex.complete:
            self.stats.ir_exchanges_dropped += 1
            log.info("robot %d: IR exchange with %d dropped (wait over: own table %s, theirs %s)",
                     self.robot_id, ex.partner_id, "across" if ex.acked else "not across",
                     "merged" if ex.received_tag is not None else "not merged")
        self._exchange = None
        self._count_board_errors()

    def _count_board_errors(self) -> None:
        """Add the board's broken-frame counters since the last look (u16 each, saturating on
        the board at 0xFFFF: a counter never goes back, one that stopped at its top adds 0)."""
        try:
            d = self.rnb.read_diagnostics()
        except Exception:  # noqa: BLE001 - a failed read costs a count, never the loop
            return
        now = (int(d.err_ir_crc), int(d.err_ir_collision))
        if self._board_errors is not None:
            self.stats.ir_frames_failed += sum(max(0, a - b) for a, b in zip(now, self._board_errors))
        self._board_errors = now


def ir_link(rnb, robot_id: int, key: bytes, expected_shape, clock=time.monotonic) -> IrTableLink:
    """The robot's IR link (``sharing = "ir"``) on its RnB client."""
    return IrTableLink(rnb, robot_id, key, expected_shape, clock=clock)
