"""A vehicle-side MAVLink mission-protocol peer that behaves like ArduPilot, for upload tests.

It speaks real MAVLink 2 over a real loopback UDP socket through its own pymavlink connection,
in a thread: it sends HEARTBEATs, answers MISSION_COUNT by requesting each item, re-requests the
pending item every `request_period_s` and cancels after `cancel_after_s` without an item
(ArduPilot's own 1 s and 8 s by default; `PeerConfig.fast` runs the same clock faster),
starts over on a new MISSION_COUNT from the same ground station, replies
MAV_MISSION_INVALID_SEQUENCE to a duplicate item and MAV_MISSION_ERROR to an item outside a
transfer, clears on MISSION_CLEAR_ALL, stores what ArduPilot stores (altitude in centimetres, a
waypoint's hold in whole seconds) and answers item 0 of a read-back with its own home. It follows
ArduPilot's `MissionItemProtocol` (libraries/GCS_MAVLink).

The link loses messages in each direction on its own: independently, or in Gilbert–Elliott bursts
(a two-state chain that drops every message in its bad state) of a given mean length.
"""

from __future__ import annotations

import dataclasses
import threading
import time
from typing import Any

import numpy as np
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

MISSION = mavlink2.MAV_MISSION_TYPE_MISSION


@dataclasses.dataclass(frozen=True)
class PeerConfig:
    """How the simulated vehicle behaves; the timings are ArduPilot's."""

    system_id: int = 1
    component_id: int = 1
    heartbeat_period_s: float = 1.0
    request_period_s: float = 1.0
    cancel_after_s: float = 8.0
    use_mission_request: bool = False  # request items with MISSION_REQUEST, as older firmware does
    deny: bool = False  # answer MISSION_COUNT with MAV_MISSION_DENIED
    max_items: int = 700
    signing_key: bytes | None = None  # when set, unsigned or wrongly signed messages are dropped
    loss: float = 0.0  # share of the messages dropped, in each direction
    mean_burst: float | None = None  # None: each message is lost on its own; else the mean run of losses
    seed: int = 0
    corrupt_readback_item: int | None = None  # this item's param1 is off by one on read-back
    silent_after_item: int | None = None  # the link dies (both ways) once this item has arrived
    deaf_after_item: int | None = None  # the uplink dies once this item has arrived
    deaf_for_s: float | None = None  # ... and comes back after this long (None: never)
    readback_silent_from: int | None = None  # read-back requests of this item and later go unanswered
    drop_final_ack: bool = False
    # A late MAV_MISSION_ERROR (ArduPilot's answer to a duplicate of the last item, once the
    # transfer has ended) reaches the ground station just as its read-back starts.
    late_error_ack: bool = False
    home: tuple[float, float, float] = (40.4851, -74.4361, 12.0)

    @classmethod
    def fast(cls, times: float = 10, **changes: Any) -> PeerConfig:
        """ArduPilot's clock `times` faster (by default heartbeat and re-request 0.1 s, cancel 0.8 s)."""
        clock = {"heartbeat_period_s": 1 / times, "request_period_s": 1 / times, "cancel_after_s": 8 / times}
        return cls(**{**clock, **changes})


class LossyLink:
    """Which messages one direction of the link drops: independent, or Gilbert–Elliott bursts."""

    def __init__(self, loss: float, mean_burst: float | None, rng: np.random.Generator) -> None:
        if not 0 <= loss < 1 or (mean_burst is not None and mean_burst < 1):
            raise ValueError(f"loss {loss} must be in [0, 1) and a mean burst >= 1 message")
        self.rng = rng
        self.loss = loss
        # Bad → good with probability 1/mean_burst; good → bad chosen so the bad state holds `loss`
        # of the time: the stationary share p / (p + r) of a two-state chain.
        self.leave_bad = 1.0 / mean_burst if mean_burst is not None else None
        self.enter_bad = loss * self.leave_bad / (1 - loss) if self.leave_bad is not None else None
        self.bad = False

    def drops(self) -> bool:
        """Whether the next message is lost."""
        if self.leave_bad is None or self.enter_bad is None:
            return bool(self.rng.random() < self.loss)
        self.bad = bool(self.rng.random() < (1 - self.leave_bad if self.bad else self.enter_bad))
        return self.bad


class VehiclePeer:
    """The simulated vehicle; use as a context manager. `gcs_connect` is what the uploader dials."""

    def __init__(self, config: PeerConfig = PeerConfig(), listen: str = "udpin:127.0.0.1:0") -> None:
        self.config = config
        self.conn: Any = mavutil.mavlink_connection(
            listen, source_system=config.system_id, source_component=config.component_id
        )
        self.conn.mav = mavlink2.MAVLink(
            self.conn, srcSystem=config.system_id, srcComponent=config.component_id
        )
        self.conn.mav.robust_parsing = True
        self.conn.WIRE_PROTOCOL_VERSION = "2.0"
        self.conn.first_byte = False
        if config.signing_key is not None:
            self.conn.setup_signing(config.signing_key, sign_outgoing=True, allow_unsigned_callback=None)
        up, down = np.random.default_rng(config.seed).spawn(2)
        self.uplink = LossyLink(config.loss, config.mean_burst, up)  # ground station → vehicle
        self.downlink = LossyLink(config.loss, config.mean_burst, down)
        home = self._item(0, mavlink2.MAV_FRAME_GLOBAL, 16, 0, 0, 0, 0, *config.home)
        self.stored: list[Any] = [home]
        self.completed_uploads = 0
        self.cleared = 0
        self.rejected = 0  # messages refused for their signature
        self.dropped = 0  # messages lost to the simulated packet loss, both directions
        self._receiving: list[Any | None] | None = None
        self._expected = 0
        self._sender = (0, 0)
        self._peer_of_last = (0, 0)
        self._last_rx = self._last_request = 0.0
        self._silent = False
        self._deaf = False
        self._deaf_until = float("inf")
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    @property
    def gcs_connect(self) -> str:
        """The connection string a ground station uses to reach this peer."""
        host, port = self.conn.port.getsockname()
        return f"udpout:{host}:{port}"

    def __enter__(self) -> VehiclePeer:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join(timeout=5)
        self.conn.close()

    def _item(self, seq: int, frame: int, command: int, *values: float) -> Any:
        p1, p2, p3, p4, lat, lon, alt = values
        return mavlink2.MAVLink_mission_item_int_message(
            0, 0, seq, frame, command, 0, 1, p1, p2, p3, p4, round(lat * 1e7), round(lon * 1e7), alt, MISSION
        )

    def _lost(self, direction: LossyLink) -> bool:
        lost = direction.drops()
        self.dropped += lost
        return lost

    def _send(self, msg: Any) -> None:
        if self._silent or self._lost(self.downlink):
            return
        self.conn.mav.send(msg)

    def _ack(self, result: int) -> None:
        self._send(self.conn.mav.mission_ack_encode(*self._peer_of_last, result, MISSION))

    def _request(self, seq: int) -> None:
        self._last_request = time.monotonic()
        if self.config.use_mission_request:
            self._send(self.conn.mav.mission_request_encode(*self._sender, seq, MISSION))
        else:
            self._send(self.conn.mav.mission_request_int_encode(*self._sender, seq, MISSION))

    def _run(self) -> None:
        next_heartbeat = 0.0
        while not self._stop.is_set():
            now = time.monotonic()
            if now >= next_heartbeat:
                next_heartbeat = now + self.config.heartbeat_period_s
                self._send(self.conn.mav.heartbeat_encode(12, 3, 0, 0, 4))  # submarine, ArduPilot
            self._tick(now)
            if self._deaf and now > self._deaf_until:
                self._deaf = False
            msg = self.conn.recv_match(blocking=True, timeout=0.01)
            if msg is None:
                continue
            if msg.get_type() == "BAD_DATA":
                self.rejected += "signature" in str(getattr(msg, "reason", ""))
                continue
            if self._silent or self._deaf or self._lost(self.uplink):
                continue
            if getattr(msg, "target_system", self.config.system_id) != self.config.system_id:
                continue
            if getattr(msg, "mission_type", MISSION) != MISSION:
                continue
            self._peer_of_last = (msg.get_srcSystem(), msg.get_srcComponent())
            handler = getattr(self, f"_on_{msg.get_type().lower()}", None)
            if handler is not None:
                handler(msg)

    def _tick(self, now: float) -> None:
        if self._receiving is None:
            return
        if now - self._last_rx > self.config.cancel_after_s:
            self._receiving = None
            self._send(self.conn.mav.mission_ack_encode(*self._sender, 15, MISSION))  # OPERATION_CANCELLED
        elif now - self._last_request > self.config.request_period_s:
            self._request(self._expected)

    def _on_mission_count(self, msg: Any) -> None:
        if self.config.deny:
            self._ack(mavlink2.MAV_MISSION_DENIED)
            return
        if self._receiving is not None and self._peer_of_last != self._sender:
            self._ack(mavlink2.MAV_MISSION_DENIED)
            return
        if msg.count > self.config.max_items:
            self._ack(mavlink2.MAV_MISSION_NO_SPACE)
            return
        self._receiving = [None] * msg.count
        self._expected = 0
        self._sender = self._peer_of_last
        self._last_rx = time.monotonic()
        self._request(0)

    def _on_mission_item_int(self, msg: Any) -> None:
        if self._receiving is None:
            self._ack(mavlink2.MAV_MISSION_ERROR)
            return
        if msg.seq != self._expected:
            self._ack(mavlink2.MAV_MISSION_INVALID_SEQUENCE)
            return
        hold = float(int(msg.param1)) if msg.command == 16 else msg.param1
        self._receiving[msg.seq] = mavlink2.MAVLink_mission_item_int_message(
            0, 0, msg.seq, msg.frame, msg.command, 0, msg.autocontinue, hold, msg.param2, msg.param3,
            msg.param4, msg.x, msg.y, round(msg.z * 100) / 100, MISSION,
        )  # fmt: skip
        self._expected += 1
        self._last_rx = time.monotonic()
        if msg.seq == self.config.deaf_after_item and self._deaf_until == float("inf"):  # once
            self._deaf = True
            self._deaf_until = self._last_rx + (self.config.deaf_for_s or float("inf"))
        if msg.seq == self.config.silent_after_item:
            self._silent = True
            return
        if self._expected < len(self._receiving):
            self._request(self._expected)
            return
        # Item 0 is home: ArduPilot keeps its own.
        self.stored = [self.stored[0], *self._receiving[1:]]
        self._receiving = None
        self.completed_uploads += 1
        if not self.config.drop_final_ack:
            self._ack(mavlink2.MAV_MISSION_ACCEPTED)

    def _on_mission_clear_all(self, msg: Any) -> None:
        self.stored = self.stored[:1]
        self._receiving = None
        self.cleared += 1
        self._ack(mavlink2.MAV_MISSION_ACCEPTED)

    def _on_mission_request_list(self, msg: Any) -> None:
        if self._receiving is not None:
            self._ack(mavlink2.MAV_MISSION_DENIED)
            return
        if self.config.late_error_ack:
            self._ack(mavlink2.MAV_MISSION_ERROR)
        self._send(self.conn.mav.mission_count_encode(*self._peer_of_last, len(self.stored), MISSION))

    def _on_mission_request_int(self, msg: Any) -> None:
        if self._receiving is not None:
            self._ack(mavlink2.MAV_MISSION_DENIED)
            return
        if msg.seq >= len(self.stored):
            self._ack(mavlink2.MAV_MISSION_INVALID_SEQUENCE)
            return
        if self.config.readback_silent_from is not None and msg.seq >= self.config.readback_silent_from:
            return
        item = self.stored[msg.seq]
        p1 = item.param1 + (1 if msg.seq == self.config.corrupt_readback_item else 0)
        self._send(
            self.conn.mav.mission_item_int_encode(
                *self._peer_of_last, item.seq, item.frame, item.command, 0, item.autocontinue, p1,
                item.param2, item.param3, item.param4, item.x, item.y, item.z, MISSION,
            )
        )  # fmt: skip
