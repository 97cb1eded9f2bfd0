"""Mission upload over MAVLink (the mission protocol, mission_type 0), verified by reading it back.

Sequence (docs/design.md §9): wait for the vehicle's HEARTBEAT; send MISSION_COUNT; answer each
MISSION_REQUEST_INT or MISSION_REQUEST with MISSION_ITEM_INT (lat/lon in degE7; sequence 0 is
home on ArduPilot); the vehicle ends with MISSION_ACK. Then MISSION_REQUEST_LIST → MISSION_COUNT
→ MISSION_REQUEST_INT per item, and every item is compared with what was sent.

On a lossy link (radios drop up to ~60 % in bursts): each step waits a timeout adapted to the
measured round trip (RFC 6298's smoothed estimate); when the vehicle's next request does not
come, the last item asked for is sent again with the next few (`_send_items`); a vehicle
that cancels (ArduPilot does after 8 s without an item) or shows it is no longer receiving gets
the whole upload again, a few times; the vehicle silent for `timeout × (retries + 1)` ends the
upload, and so does the total time bound. A final MISSION_ACK lost on the link is not a failure: the read-back decides,
and its failure says the vehicle accepted an upload whose copy is unverified.
"""

from __future__ import annotations

import contextlib
import io
import math
import struct
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from uwmarl_cli.errors import ConfigError, InputError, MissionError, OptionError, UploadError
from uwmarl_cli.mission import Mission, read_mission, validate_ardusub
from uwmarl_cli.mission.model import MAV_CMD_NAV_WAYPOINT, MAV_FRAME_GLOBAL
from uwmarl_cli.mission.rules import EMPTY_MISSION

MISSION_TYPE_MISSION = 0
_ACCEPTED = 0
_ERROR = 1
_INVALID_SEQUENCE = 13
_OPERATION_CANCELLED = 15
_MAV_TYPE_GCS = 6
_MAV_AUTOPILOT_INVALID = 8
_GCS_SYSTEM = 255
_GCS_COMPONENT = 190  # MAV_COMP_ID_MISSIONPLANNER, as QGroundControl and MAVProxy use
_HEARTBEAT_PERIOD_S = 1.0
#: The shortest and longest step timeout, as shares of the given one (1.5 s → 75 ms and 0.75 s,
#: below ArduPilot's 1 s re-request): the measured round trip decides within them.
_MIN_TIMEOUT_SHARE = 1 / 20
_MAX_TIMEOUT_SHARE = 1 / 2
#: How far past the item last asked for a late request's answer may reach.
_AHEAD = 3
#: Uploads started again after the vehicle cancelled one, before the upload fails.
_RESTARTS = 3
_REQUESTS = ["MISSION_REQUEST_INT", "MISSION_REQUEST"]
_EXACT_FIELDS = ("command", "frame", "x", "y", "autocontinue")
_FLOAT32_FIELDS = ("param1", "param2", "param3", "param4", "z")
_HINTS = {
    "MAV_MISSION_DENIED": "the vehicle is busy with another transfer or does not accept missions",
    "MAV_MISSION_NO_SPACE": "the vehicle holds fewer items than this mission has",
    "MAV_MISSION_UNSUPPORTED_FRAME": "an item's frame is not supported",
    "MAV_MISSION_UNSUPPORTED": "an item's command is not supported",
}

@dataclass(frozen=True)
class UploadReport:
    """What an upload (or a clear) did: where, how many items (home included), the ACK, what was read back."""

    connect: str
    target_system: int
    target_component: int
    items: int
    ack: str  # the MAV_MISSION_RESULT name, or "lost" when the read-back proved the upload
    vehicle_home: tuple[float, float, float] | None  # item 0 as the vehicle reports it (lat, lon, alt)
    timeouts: int  # steps that timed out and were retried
    signed: bool
    restarts: int = 0  # uploads started again after the vehicle cancelled
    round_trip_s: float | None = None  # the smoothed round trip measured (None: no clean sample)
    elapsed_s: float = 0.0


def read_signing_key(path: Path) -> bytes:
    """Read a MAVLink 2 signing key: a file of 32 raw bytes or of 64 hex characters."""
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise InputError(path, f"cannot read signing key ({exc.strerror or exc})") from None
    if len(data) == 32:
        return data
    text = data.strip()
    if len(text) == 64:
        try:
            return bytes.fromhex(text.decode("ascii"))
        except (UnicodeDecodeError, ValueError):
            pass
    raise InputError(
        path, f"a signing key is 32 raw bytes or 64 hex characters, this file has {len(data)} bytes"
    )


def upload_file(
    path: Path | None,
    connect: str,
    *,
    target_system: int = 1,
    timeout_s: float = 1.5,
    retries: int = 5,
    max_time_s: float | None = None,
    signing_key_path: Path | None = None,
    clear: bool = False,
) -> UploadReport:
    """Upload the `.plan` or `.waypoints` file `path` with `upload` (signing key read from a file).

    `clear` erases the vehicle's mission instead (MISSION_CLEAR_ALL, then read back): it takes no
    file or one without items, and is the only way an empty mission reaches the vehicle.
    """
    mission = read_mission(path) if path is not None else None
    key = read_signing_key(signing_key_path) if signing_key_path is not None else None
    options: dict[str, Any] = {
        "target_system": target_system, "timeout_s": timeout_s, "retries": retries, "max_time_s": max_time_s,
        "signing_key": key,
    }  # fmt: skip
    if clear:
        if mission is not None and mission.items:
            raise OptionError(
                "clear", "True", f"erases the vehicle's mission; {path} has {len(mission.items)} items"
            )
        return clear_mission(connect, **options)
    if mission is None:
        raise ConfigError("upload_file needs a mission file, or clear = True to erase the vehicle's mission")
    if not mission.items:
        raise MissionError(f"{path}: {EMPTY_MISSION}")
    return upload(mission, connect, **options)


def upload(
    mission: Mission,
    connect: str,
    *,
    target_system: int = 1,
    timeout_s: float = 1.5,
    retries: int = 5,
    max_time_s: float | None = None,
    signing_key: bytes | None = None,
) -> UploadReport:
    """Upload `mission` to the vehicle at `connect`, read it back and compare it item by item.

    Args:
        connect: `udpout:HOST:PORT`, `udpin:HOST:PORT`, `tcp:HOST:PORT` or `serial:DEV[,BAUD]`.
        target_system: the vehicle's MAVLink system id.
        timeout_s: a step waits between `timeout_s / 20` and `timeout_s / 2`, as the measured
            round trip says; the vehicle silent for `timeout_s * (retries + 1)` ends the upload
            (its heartbeat is awaited twice as long).
        retries: see `timeout_s`.
        max_time_s: the longest the whole upload and read-back may take (None: a bound from the
            mission's size and the timeout, `default_max_time_s`).
        signing_key: 32-byte MAVLink 2 signing key, for vehicles that require signed messages.

    Raises:
        MissionError: the mission has no items or breaks ArduSub's rules (nothing is sent).
        UploadError: no heartbeat, the vehicle refused or kept cancelling the mission, it fell
            silent, the time ran out, or the mission read back differs from the one sent; the
            message says which item and whether the vehicle holds the new mission unverified.
    """
    validate_ardusub(mission, max_items=None)
    with _Session(
        connect, target_system, timeout_s, retries, max_time_s, signing_key, len(mission.items) + 1
    ) as run:
        wire = _wire_items(run.link, mission, target_system, run.component)
        run.measure_round_trip()
        while True:
            ack = _send_items(run, wire)
            got = _read_back(run, wire, ack)
            # No final ACK and another mission read back: the vehicle had dropped the transfer
            # (its cancel lost) before the last item; send it again.
            if ack != "lost" or len(got) == len(wire) or run.restarts >= _RESTARTS:
                break
            run.restarts += 1
        _compare(wire, got)
        return run.report(len(wire), ack, got)


def clear_mission(
    connect: str,
    *,
    target_system: int = 1,
    timeout_s: float = 1.5,
    retries: int = 5,
    max_time_s: float | None = None,
    signing_key: bytes | None = None,
) -> UploadReport:
    """Erase the mission of the vehicle at `connect` (MISSION_CLEAR_ALL) and read back that it holds none.

    Arguments and errors as for `upload`; ArduPilot keeps its home as item 0 after a clear.
    """
    with _Session(connect, target_system, timeout_s, retries, max_time_s, signing_key, 1) as run:
        link = run.link
        clear = link.conn.mav.mission_clear_all_encode(*link.target, MISSION_TYPE_MISSION)
        ack = run.exchange(clear, ["MISSION_ACK"], lambda m: m.type != _INVALID_SEQUENCE, lambda m: None)
        if ack is None:
            raise UploadError(
                f"{connect}: timed out: the vehicle did not answer MISSION_CLEAR_ALL within "
                f"{run.patience_s:g} s; its mission may or may not be cleared"
            )
        if ack.type != _ACCEPTED:
            name = _result_name(link.mav_module, ack.type)
            raise UploadError(f"{connect}: the vehicle refused to clear its mission: {name}{_hint(name)}")
        got = _read_back(run, [], "MAV_MISSION_ACCEPTED")
        if len(got) > 1:
            raise UploadError(
                f"{connect}: the vehicle accepted the clear but still holds {len(got)} items (home included)"
            )
        return run.report(len(got), "MAV_MISSION_ACCEPTED", got)


def default_max_time_s(items: int, timeout_s: float, retries: int) -> float:
    """The bound on an upload's total time when none is given: a few silences, and 4 timeouts per item."""
    return (_RESTARTS + 1) * timeout_s * (retries + 1) + 4 * timeout_s * items


class _Timer:
    """The step timeout from the measured round trip (RFC 6298: srtt + 4 rttvar), within bounds.

    The ceiling (until a round trip is measured, too) stays below the vehicle's own re-request
    period, or a lost request would wait for the vehicle; the floor keeps duplicates fewer
    than a vehicle can answer. Not doubled on a miss: on a radio link a miss is loss, not
    congestion, and each try is one more chance before the vehicle gives up.
    """

    def __init__(self, floor_s: float, ceiling_s: float) -> None:
        self.floor_s = floor_s
        self.ceiling_s = ceiling_s
        self.srtt: float | None = None
        self.rttvar = 0.0

    @property
    def timeout_s(self) -> float:
        if self.srtt is None:
            return self.ceiling_s
        return min(self.ceiling_s, max(self.floor_s, self.srtt + 4 * self.rttvar))

    def sample(self, rtt_s: float) -> None:
        """Take one round trip."""
        if self.srtt is None:
            self.srtt, self.rttvar = rtt_s, rtt_s / 2
        else:
            self.rttvar = 0.75 * self.rttvar + 0.25 * abs(self.srtt - rtt_s)
            self.srtt = 0.875 * self.srtt + 0.125 * rtt_s


class _Session:
    """One upload's link, clocks and bounds: the heartbeat wait, the step timer, the patience and the deadline."""

    def __init__(
        self,
        connect: str,
        target_system: int,
        timeout_s: float,
        retries: int,
        max_time_s: float | None,
        signing_key: bytes | None,
        items: int,
    ) -> None:
        if not (math.isfinite(timeout_s) and timeout_s > 0):
            raise OptionError("timeout_s", f"{timeout_s:g}", "expected a finite number of seconds > 0")
        if retries < 0:
            raise OptionError("retries", str(retries), "expected 0 or more")
        if not 1 <= target_system <= 255:
            raise OptionError("target_system", str(target_system), "a MAVLink system id is 1..255")
        if max_time_s is not None and not (math.isfinite(max_time_s) and max_time_s > 0):
            raise OptionError("max_time_s", f"{max_time_s:g}", "expected a finite number of seconds > 0")
        if signing_key is not None and len(signing_key) != 32:
            raise OptionError("signing_key", f"{len(signing_key)} bytes", "a MAVLink signing key is 32 bytes")
        self.connect = connect
        self.patience_s = timeout_s * (retries + 1)
        self.max_time_s = (
            max_time_s if max_time_s is not None else default_max_time_s(items, timeout_s, retries)
        )
        self.timer = _Timer(timeout_s * _MIN_TIMEOUT_SHARE, timeout_s * _MAX_TIMEOUT_SHARE)
        self.signed = signing_key is not None
        self.restarts = 0
        self.started = time.monotonic()
        self.link = _Link(connect, timeout_s, signing_key)
        self.component = 0
        self._target_system = target_system

    def __enter__(self) -> _Session:
        try:
            # Twice the patience: a 1 Hz heartbeat is all a vehicle sends unasked, and it may be lost.
            self.component = self.link.wait_heartbeat(self._target_system, wait_s=2 * self.patience_s)
        except BaseException:
            self.link.close()
            raise
        return self

    def __exit__(self, *exc: object) -> None:
        self.link.close()

    def measure_round_trip(self) -> None:
        """Time a MISSION_REQUEST_LIST → MISSION_COUNT exchange, so the upload's steps start adapted.

        The upload itself cannot be timed: the vehicle re-requests an item on its own clock, and
        an answer to a lost request comes a re-request period late. No answer leaves the
        timeout as given.
        """
        listing = self.link.conn.mav.mission_request_list_encode(*self.link.target, MISSION_TYPE_MISSION)
        self.exchange(listing, ["MISSION_COUNT"], lambda m: True, lambda m: None, self.timer.ceiling_s * 4)

    def out_of_time(self) -> bool:
        return time.monotonic() - self.started > self.max_time_s

    def report(self, items: int, ack: str, got: list[Any]) -> UploadReport:
        home = (got[0].x / 1e7, got[0].y / 1e7, float(got[0].z)) if got else None
        return UploadReport(
            connect=self.connect,
            target_system=self.link.target[0],
            target_component=self.component,
            items=items,
            ack=ack,
            vehicle_home=home,
            timeouts=self.link.timeouts,
            signed=self.signed,
            restarts=self.restarts,
            round_trip_s=self.timer.srtt,
            elapsed_s=time.monotonic() - self.started,
        )

    def exchange(
        self,
        request: Any,
        types: list[str],
        accept: Callable[[Any], bool],
        serve: Callable[[Any], None],
        patience_s: float | None = None,
    ) -> Any:
        """Send `request` and return the first reply of `types` that `accept`s, resending on each timeout.

        Each answer times a round trip from the last copy sent (the vehicle answers these only
        when asked; an answer to an earlier copy can only make the estimate short, and the
        timeout's floor bounds that). `serve` answers the vehicle's own item requests meanwhile.
        Returns None when the vehicle stays silent for `patience_s` (default: the session's)
        or the time bound runs out.
        """
        link, timer = self.link, self.timer
        begun = time.monotonic()
        while time.monotonic() - begun <= (patience_s or self.patience_s) and not self.out_of_time():
            sent_at = time.monotonic()
            link.send(request)
            while (wait := sent_at + timer.timeout_s - time.monotonic()) > 0:
                msg = link.recv([*types, *_REQUESTS], wait)
                if msg is None:
                    break
                if msg.get_type() in _REQUESTS:
                    serve(msg)
                elif accept(msg):
                    timer.sample(time.monotonic() - sent_at)
                    return msg
            link.timeouts += 1
        return None


class _Link:
    """One MAVLink 2 connection to the vehicle: sends our GCS heartbeat and filters what arrives."""

    def __init__(self, connect: str, timeout_s: float, signing_key: bytes | None) -> None:
        from pymavlink import mavutil
        from pymavlink.dialects.v20 import ardupilotmega

        self.connect = connect
        self.timeouts = 0
        self.mav_module: Any = ardupilotmega
        self.last_heard = 0.0  # when anything last came from the target (heartbeats too)
        device, baud = _parse_connect(connect)
        # pymavlink prints each refused TCP attempt ("... sleeping") before it retries; the
        # upload's own error says what failed, in one line.
        try:
            with contextlib.redirect_stdout(io.StringIO()):
                self.conn: Any = mavutil.mavlink_connection(
                    device, baud=baud, source_system=_GCS_SYSTEM, source_component=_GCS_COMPONENT
                )
        except (OSError, ValueError) as exc:
            raise UploadError(f"cannot open {connect}: {exc}") from None
        except ImportError:  # pymavlink opens serial ports through the optional pyserial package
            raise UploadError(
                f"cannot open {connect}: serial links need the pyserial package installed"
            ) from None
        # Always MAVLink 2 (signing, mission_type): replace the parser pymavlink chose from the
        # environment, and stop it from swapping parsers on the first frame it sees.
        self.conn.mav = ardupilotmega.MAVLink(self.conn, srcSystem=_GCS_SYSTEM, srcComponent=_GCS_COMPONENT)
        self.conn.mav.robust_parsing = True
        self.conn.WIRE_PROTOCOL_VERSION = "2.0"
        self.conn.first_byte = False
        if signing_key is not None:
            # The vehicle decides what it accepts; we sign everything we send.
            self.conn.setup_signing(signing_key, sign_outgoing=True, allow_unsigned_callback=lambda *_: True)
        self.target = (0, 0)
        # Often enough that a vehicle listening on UDP learns our address even on a lossy link.
        self._heartbeat_period_s = min(_HEARTBEAT_PERIOD_S, timeout_s)
        self._next_heartbeat = 0.0

    def close(self) -> None:
        self.conn.close()

    def send(self, msg: Any) -> None:
        self._heartbeat()
        self.conn.mav.send(msg)

    def _heartbeat(self) -> None:
        now = time.monotonic()
        if now >= self._next_heartbeat:
            self._next_heartbeat = now + self._heartbeat_period_s
            self.conn.mav.send(self.conn.mav.heartbeat_encode(_MAV_TYPE_GCS, _MAV_AUTOPILOT_INVALID, 0, 0, 0))

    def recv(self, types: list[str], wait_s: float, accept: Callable[[Any], bool] = lambda m: True) -> Any:
        """Return the next message of `types` from the target that `accept`s, or None after `wait_s`.

        None only once nothing is waiting on the link: a backlog is read before a step is
        retried, or every retry would add to it.
        """
        deadline = time.monotonic() + wait_s
        while True:
            left = deadline - time.monotonic()
            self._heartbeat()
            if left > 0:
                msg = self.conn.recv_match(blocking=True, timeout=min(left, self._heartbeat_period_s))
            else:
                msg = self.conn.recv_match(blocking=False)
                if msg is None:
                    return None
            if msg is None or not self._from_target(msg):
                continue
            self.last_heard = time.monotonic()
            if msg.get_type() not in types:
                continue
            if getattr(msg, "mission_type", MISSION_TYPE_MISSION) != MISSION_TYPE_MISSION:
                continue
            if accept(msg):
                return msg

    def _from_target(self, msg: Any) -> bool:
        if msg.get_type() == "BAD_DATA":
            return False
        if self.target == (0, 0):
            return True
        if (msg.get_srcSystem(), msg.get_srcComponent()) != self.target:
            return False
        return getattr(msg, "target_system", 0) in (0, _GCS_SYSTEM)

    def wait_heartbeat(self, target_system: int, wait_s: float) -> int:
        """Wait for the autopilot heartbeat of `target_system`; return its component id."""
        heard: set[int] = set()

        def autopilot(msg: Any) -> bool:
            heard.add(msg.get_srcSystem())
            return bool(
                msg.get_srcSystem() == target_system
                and msg.type != _MAV_TYPE_GCS
                and msg.autopilot != _MAV_AUTOPILOT_INVALID
            )

        msg = self.recv(["HEARTBEAT"], wait_s, autopilot)
        if msg is None:
            others = f"; heard only systems {sorted(heard)}" if heard else ""
            raise UploadError(
                f"{self.connect}: no HEARTBEAT from system {target_system} within {wait_s:g} s{others}; "
                "check the connection string, the vehicle's power and its system id"
            )
        self.target = (target_system, msg.get_srcComponent())
        return int(msg.get_srcComponent())


def _parse_connect(connect: str) -> tuple[str, int]:
    """Turn a connection string into pymavlink's device name and baud rate."""
    scheme, _, rest = connect.partition(":")
    if scheme == "serial" and rest:
        device, _, baud = rest.partition(",")
        if not baud:
            return device, 115200
        if baud.isdigit() and int(baud) > 0:
            return device, int(baud)
        raise OptionError("connect", connect, f"baud rate {baud!r} is not a positive number")
    if scheme in ("udpout", "udpin", "tcp"):
        host, _, port = rest.rpartition(":")
        if host and port.isdigit() and 1 <= int(port) <= 65535:
            return connect, 115200
        raise OptionError("connect", connect, f"expected {scheme}:HOST:PORT with a port in 1..65535")
    raise OptionError(
        "connect", connect, "expected udpout:HOST:PORT, udpin:HOST:PORT, tcp:HOST:PORT or serial:DEV[,BAUD]"
    )


def _wire_items(link: _Link, mission: Mission, target_system: int, component: int) -> list[Any]:
    """MISSION_ITEM_INT messages for home (sequence 0) and every item of `mission`."""
    home = (MAV_FRAME_GLOBAL, MAV_CMD_NAV_WAYPOINT, 1, 0.0, 0.0, 0.0, 0.0)
    rows = [(*home, mission.home_lat_deg, mission.home_lon_deg, mission.home_alt_m)]
    rows += [(i.frame, i.command, int(i.autocontinue), *i.params) for i in mission.items]
    mav = link.conn.mav
    return [
        mav.mission_item_int_encode(
            target_system, component, seq, frame, command, 0, auto, p1, p2, p3, p4,
            round(lat * 1e7), round(lon * 1e7), alt, MISSION_TYPE_MISSION,
        )
        for seq, (frame, command, auto, p1, p2, p3, p4, lat, lon, alt) in enumerate(rows)
    ]  # fmt: skip


def _send_items(run: _Session, wire: list[Any]) -> str:
    """Run the upload; return the final ACK's name, or "lost" when every item went out but no ACK came.

    An item goes out when the vehicle asks for it. When its next request is late, the item it
    asked for last goes out again with the ones after it up to one past the highest sent (at
    most `_AHEAD`): the first copy or the request may have been lost, and the vehicle takes
    whichever it waits for (ArduPilot checks only the sequence number) and answers the others
    with INVALID_SEQUENCE, without waiting for its own 1 s re-request. A request beyond these
    belongs to a transfer that was cancelled and is ignored.
    """
    link, timer = run.link, run.timer
    count = len(wire)
    begin = link.conn.mav.mission_count_encode(*link.target, count, MISSION_TYPE_MISSION)
    highest = -1  # the highest sequence number the vehicle has asked for in this transfer
    top = -1  # the highest item sent in this transfer
    cancelled = ""  # what the vehicle's last cancel interrupted, for the error if it comes to one
    link.send(begin)
    sent_at = progress_at = time.monotonic()
    sent_once = False  # the last message went out once, on request: its answer may time a round trip

    def send(seq: int) -> None:
        nonlocal top
        link.send(wire[seq])
        top = max(top, seq)

    def restart(why: str) -> None:
        nonlocal highest, top, cancelled, sent_at, progress_at, sent_once
        run.restarts += 1
        if run.restarts > _RESTARTS:
            raise UploadError(
                f"{run.connect}: {why}, for the {_RESTARTS + 1}th time (waiting for item {max(highest, 0)} of "
                f"{count}, home included); the mission is not uploaded"
            )
        cancelled = f"{why} waiting for item {max(highest, 0)} of {count}"
        highest = top = -1
        link.send(begin)
        sent_at = progress_at = time.monotonic()
        sent_once = False

    while True:
        if run.out_of_time():
            raise UploadError(
                f"{run.connect}: timed out: the upload did not end within {run.max_time_s:g} s (the vehicle had "
                f"asked for item {max(highest, 0)} of {count}, home included); the mission is not uploaded"
            )
        msg = link.recv([*_REQUESTS, "MISSION_ACK"], sent_at + timer.timeout_s - time.monotonic())
        now = time.monotonic()
        if msg is None:
            link.timeouts += 1
            if now - progress_at > run.patience_s:
                if top == count - 1:
                    return "lost"
                if highest >= 0 and now - link.last_heard < run.patience_s:
                    # Heard, not asked: the vehicle dropped the transfer and its cancel was lost.
                    restart("the vehicle stopped asking for items")
                    continue
                # A vehicle that requires signing silently drops unsigned (or wrongly signed) messages.
                hint = (
                    "; if the vehicle requires MAVLink signing, give its `signing_key`"
                    if highest < 0 and not cancelled
                    else ""
                )
                before = f"; before that, {cancelled}" if cancelled else ""
                raise UploadError(
                    f"{run.connect}: timed out: the vehicle did not request item {highest + 1} of {count} "
                    f"(home included) within {run.patience_s:g} s{before}; the mission is not uploaded{hint}"
                )
            if highest < 0:
                link.send(begin)
            else:
                # The vehicle waits for one of these (it asked for `highest`, has at most `top`).
                for seq in range(highest, min(top + 2, highest + _AHEAD + 1, count)):
                    send(seq)
            sent_at, sent_once = now, False
            continue
        if msg.get_type() != "MISSION_ACK":
            if not highest <= msg.seq <= top + 1 or msg.seq >= count:
                continue
            if msg.seq > highest:
                # An answer later than the timeout may be the vehicle's own re-request, on its
                # clock; one sooner is the round trip, and keeps the estimate from staying high.
                if sent_once and msg.seq == highest + 1 and now - sent_at < timer.timeout_s:
                    timer.sample(now - sent_at)
                highest, progress_at = msg.seq, now
            sent_once = msg.seq == highest and msg.seq == top + 1
            send(msg.seq)
            sent_at = now
            continue
        if msg.type == _INVALID_SEQUENCE:
            continue  # the other item of a pair, or a duplicate of one it already has
        if top == count - 1 and msg.type in (_ACCEPTED, _ERROR):
            # ERROR after the last item answers a duplicate of it once the transfer had ended.
            return "MAV_MISSION_ACCEPTED" if msg.type == _ACCEPTED else "lost"
        if msg.type in (_ACCEPTED, _OPERATION_CANCELLED, _ERROR) and highest < 0:
            continue  # an echo of an earlier transfer, sent before our MISSION_COUNT arrived
        if msg.type == _OPERATION_CANCELLED:
            restart("the vehicle cancelled the upload (it heard nothing for too long)")
            continue
        if msg.type == _ERROR:
            # ArduPilot's answer to an item outside a transfer: it is not receiving ours any more.
            restart("the vehicle was no longer receiving the upload")
            continue
        if msg.type == _ACCEPTED:
            continue
        name = _result_name(link.mav_module, msg.type)
        raise UploadError(
            f"{run.connect}: the vehicle refused the mission after item {max(highest, 0)} of {count}: "
            f"{name}{_hint(name)}"
        )


def _read_back(run: _Session, wire: list[Any], ack: str) -> list[Any]:
    """Download the vehicle's mission (MISSION_REQUEST_LIST, then MISSION_REQUEST_INT per item).

    Raises `UploadError` saying the vehicle accepted the upload (or asked for every item) and
    where the read-back failed: the vehicle's copy is then unverified, not known to be wrong.
    """
    link = run.link
    mav = link.conn.mav

    def serve(msg: Any) -> None:
        # It still asks for the last item: our copy of it was lost, and the transfer goes on.
        if msg.seq < len(wire):
            link.send(wire[msg.seq])

    listing = mav.mission_request_list_encode(*link.target, MISSION_TYPE_MISSION)
    counted = run.exchange(listing, ["MISSION_COUNT"], lambda m: True, serve)
    step = "listing the mission"
    items = []
    if counted is not None:
        for seq in range(counted.count):
            request = mav.mission_request_int_encode(*link.target, seq, MISSION_TYPE_MISSION)
            item = run.exchange(request, ["MISSION_ITEM_INT"], _is_item(seq), serve)
            if item is None:
                step = f"at item {seq} of {counted.count}"
                break
            items.append(item)
    if counted is None or len(items) < counted.count:
        said = (
            "the vehicle accepted the mission"
            if ack == "MAV_MISSION_ACCEPTED"
            else "the vehicle asked for every item (its final ACK was lost)"
        )
        why = "the time bound ran out" if run.out_of_time() else f"no answer within {run.patience_s:g} s"
        raise UploadError(
            f"{run.connect}: {said}; read-back failed {step} ({why}): the vehicle's copy is unverified"
        )
    link.send(mav.mission_ack_encode(*link.target, _ACCEPTED, MISSION_TYPE_MISSION))
    return items


def _is_item(seq: int) -> Callable[[Any], bool]:
    return lambda msg: bool(msg.seq == seq)


def _compare(sent: list[Any], got: list[Any]) -> None:
    """Raise `UploadError` at the first item the vehicle holds differently (item 0 is its own home)."""
    if len(got) != len(sent):
        raise UploadError(
            f"read-back mismatch: the vehicle holds {len(got)} items (home included), {len(sent)} were sent; "
            "the mission is not uploaded"
        )
    # ArduPilot answers item 0 with the home it has, not the one sent: only items 1.. are compared.
    for seq in range(1, len(sent)):
        for field in (*_EXACT_FIELDS, *_FLOAT32_FIELDS):
            want, have = getattr(sent[seq], field), getattr(got[seq], field)
            if field in _FLOAT32_FIELDS:
                if math.isnan(want):  # "vehicle default": the vehicle may store anything
                    continue
                want, have = _float32(want), _float32(have)
            if want != have:
                raise UploadError(
                    f"read-back mismatch at item {seq}: {field} is {have} on the vehicle, {want} in the mission"
                )


def _float32(value: float) -> float:
    return float(struct.unpack("<f", struct.pack("<f", value))[0])


def _result_name(mav_module: Any, result: int) -> str:
    entry = mav_module.enums["MAV_MISSION_RESULT"].get(result)
    return entry.name if entry is not None else f"MAV_MISSION_RESULT {result}"


def _hint(name: str) -> str:
    hint = _HINTS.get(name)
    return f" ({hint})" if hint else ""
