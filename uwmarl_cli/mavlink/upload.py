"""Mission upload over MAVLink (the mission protocol, mission_type 0), verified by reading it back.

Sequence (DESIGN §9): wait for the vehicle's HEARTBEAT; send MISSION_COUNT; answer each
MISSION_REQUEST_INT or MISSION_REQUEST with MISSION_ITEM_INT (lat/lon in degE7; sequence 0 is
home on ArduPilot); the vehicle ends with MISSION_ACK. Then MISSION_REQUEST_LIST → MISSION_COUNT
→ MISSION_REQUEST_INT per item, and every item is compared with what was sent. Items are sent
only when the vehicle asks for one: ArduPilot re-requests every second and answers an unasked
item with an error. A final MISSION_ACK lost on the link is not a failure: the read-back decides.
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

from uwmarl_cli.errors import ConfigError, InputError, UploadError
from uwmarl_cli.mission import Mission, read_mission, validate_ardusub
from uwmarl_cli.mission.model import MAV_CMD_NAV_WAYPOINT, MAV_FRAME_GLOBAL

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
    """What an upload did: where, how many items (home included), the ACK, and what was read back."""

    connect: str
    target_system: int
    target_component: int
    items: int
    ack: str  # the MAV_MISSION_RESULT name, or "lost" when the read-back proved the upload
    vehicle_home: tuple[float, float, float]  # item 0 as the vehicle reports it (lat, lon, alt)
    timeouts: int  # steps that timed out and were retried
    signed: bool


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
    path: Path,
    connect: str,
    *,
    target_system: int = 1,
    timeout_s: float = 1.5,
    retries: int = 5,
    signing_key_path: Path | None = None,
) -> UploadReport:
    """Read a `.plan` or `.waypoints` file and upload it with `upload` (signing key read from a file)."""
    mission = read_mission(path)
    key = read_signing_key(signing_key_path) if signing_key_path is not None else None
    return upload(
        mission, connect, target_system=target_system, timeout_s=timeout_s, retries=retries, signing_key=key
    )


def upload(
    mission: Mission,
    connect: str,
    *,
    target_system: int = 1,
    timeout_s: float = 1.5,
    retries: int = 5,
    signing_key: bytes | None = None,
) -> UploadReport:
    """Upload `mission` to the vehicle at `connect`, read it back and compare it item by item.

    Args:
        connect: `udpout:HOST:PORT`, `udpin:HOST:PORT`, `tcp:HOST:PORT` or `serial:DEV[,BAUD]`.
        target_system: the vehicle's MAVLink system id.
        timeout_s: how long each step waits for the vehicle before retrying.
        retries: how many times a step is retried before the upload fails.
        signing_key: 32-byte MAVLink 2 signing key, for vehicles that require signed messages.

    Raises:
        UploadError: no heartbeat, the vehicle refused the mission, a step timed out, or the
            mission read back differs from the one sent; the message says which item.
    """
    if not (timeout_s > 0 and retries >= 0 and 1 <= target_system <= 255):
        raise ConfigError(
            f"upload needs timeout > 0, retries >= 0 and a system id in 1..255 "
            f"(got {timeout_s}, {retries}, {target_system})"
        )
    if signing_key is not None and len(signing_key) != 32:
        raise ConfigError(f"a MAVLink signing key is 32 bytes, got {len(signing_key)}")
    validate_ardusub(mission, max_items=None)
    link = _Link(connect, timeout_s, signing_key)
    try:
        component = link.wait_heartbeat(target_system, wait_s=timeout_s * (retries + 1))
        wire = _wire_items(link, mission, target_system, component)
        ack = _send_items(link, wire, retries)
        got = _read_back(link, retries)
        _compare(wire, got)
    finally:
        link.close()
    home = got[0]
    return UploadReport(
        connect=connect,
        target_system=target_system,
        target_component=component,
        items=len(wire),
        ack=ack,
        vehicle_home=(home.x / 1e7, home.y / 1e7, float(home.z)),
        timeouts=link.timeouts,
        signed=signing_key is not None,
    )


class _Link:
    """One MAVLink 2 connection to the vehicle: sends our GCS heartbeat and filters what arrives."""

    def __init__(self, connect: str, timeout_s: float, signing_key: bytes | None) -> None:
        from pymavlink import mavutil
        from pymavlink.dialects.v20 import ardupilotmega

        self.connect = connect
        self.timeout_s = timeout_s
        self.timeouts = 0
        self.mav_module: Any = ardupilotmega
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
        """Return the next message of `types` from the target that `accept`s, or None after `wait_s`."""
        deadline = time.monotonic() + wait_s
        while (left := deadline - time.monotonic()) > 0:
            self._heartbeat()
            msg = self.conn.recv_match(type=types, blocking=True, timeout=min(left, self._heartbeat_period_s))
            if msg is None or not self._from_target(msg):
                continue
            if getattr(msg, "mission_type", MISSION_TYPE_MISSION) != MISSION_TYPE_MISSION:
                continue
            if accept(msg):
                return msg
        return None

    def _from_target(self, msg: Any) -> bool:
        if self.target == (0, 0):
            return True
        if (msg.get_srcSystem(), msg.get_srcComponent()) != self.target:
            return False
        return getattr(msg, "target_system", 0) in (0, _GCS_SYSTEM)

    def exchange(self, request: Any, types: list[str], seq: int | None, retries: int, what: str) -> Any:
        """Send `request` and wait for a reply (item `seq`, when given); resend on each timeout."""

        def is_reply(msg: Any) -> bool:
            # ACKs that only say "duplicate" or "done" are echoes of earlier steps, not answers;
            # so is a generic ERROR, ArduPilot's answer to a duplicate of the last item that
            # arrives once the upload has ended. A real failure still ends in a timeout.
            if msg.get_type() == "MISSION_ACK":
                return bool(msg.type not in (_ACCEPTED, _INVALID_SEQUENCE, _ERROR))
            return seq is None or msg.seq == seq

        for attempt in range(retries + 1):
            if attempt:
                self.timeouts += 1
            self.send(request)
            msg = self.recv([*types, "MISSION_ACK"], self.timeout_s, is_reply)
            if msg is None:
                continue
            if msg.get_type() == "MISSION_ACK":
                name = _result_name(self.mav_module, msg.type)
                raise UploadError(f"{self.connect}: the vehicle refused to {what}: {name}{_hint(name)}")
            return msg
        raise UploadError(
            f"{self.connect}: timed out: the vehicle did not answer to {what} "
            f"after {retries} retries of {self.timeout_s:g} s"
        )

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
        raise ConfigError(f"--connect {connect}: baud rate {baud!r} is not a positive number")
    if scheme in ("udpout", "udpin", "tcp"):
        host, _, port = rest.rpartition(":")
        if host and port.isdigit() and 1 <= int(port) <= 65535:
            return connect, 115200
        raise ConfigError(f"--connect {connect}: expected {scheme}:HOST:PORT with a port in 1..65535")
    raise ConfigError(
        f"--connect {connect}: expected udpout:HOST:PORT, udpin:HOST:PORT, tcp:HOST:PORT or serial:DEV[,BAUD]"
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


def _send_items(link: _Link, wire: list[Any], retries: int) -> str:
    """Run the upload; return the final ACK's name, or "lost" when every item went out but no ACK came."""
    count = len(wire)
    target_system, component = link.target
    link.send(link.conn.mav.mission_count_encode(target_system, component, count, MISSION_TYPE_MISSION))
    highest = -1  # the highest sequence number the vehicle has asked for
    misses = 0
    while True:
        msg = link.recv(["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"], link.timeout_s)
        if msg is None:
            misses += 1
            link.timeouts += 1
            if misses > retries:
                if highest == count - 1:
                    return "lost"
                # A vehicle that requires signing silently drops unsigned (or wrongly signed) messages.
                hint = (
                    "; if the vehicle requires MAVLink signing, pass its --signing-key" if highest < 0 else ""
                )
                raise UploadError(
                    f"{link.connect}: timed out: the vehicle did not request item {highest + 1} of {count} "
                    f"(home included) after {retries} retries of {link.timeout_s:g} s; the mission is not "
                    f"uploaded{hint}"
                )
            if highest < 0:  # our MISSION_COUNT or the vehicle's first request was lost
                link.send(
                    link.conn.mav.mission_count_encode(target_system, component, count, MISSION_TYPE_MISSION)
                )
            continue
        if msg.get_type() != "MISSION_ACK":
            if msg.seq < count:
                link.send(wire[msg.seq])
                if msg.seq > highest:
                    highest, misses = msg.seq, 0
            continue
        if msg.type == _INVALID_SEQUENCE or (msg.type == _ACCEPTED and highest < count - 1):
            continue  # a duplicate of an item it already has, or an echo of an earlier transfer
        if highest == count - 1 and msg.type in (_ACCEPTED, _ERROR):
            # ERROR after the last item answers a duplicate of it once the transfer had ended.
            return "MAV_MISSION_ACCEPTED" if msg.type == _ACCEPTED else "lost"
        name = _result_name(link.mav_module, msg.type)
        if msg.type == _OPERATION_CANCELLED:
            raise UploadError(
                f"{link.connect}: the vehicle cancelled the upload waiting for item {max(highest, 0)} of {count} "
                "(it heard nothing for too long); the mission is not uploaded"
            )
        raise UploadError(
            f"{link.connect}: the vehicle refused the mission after item {max(highest, 0)} of {count}: "
            f"{name}{_hint(name)}"
        )


def _read_back(link: _Link, retries: int) -> list[Any]:
    """Download the vehicle's mission (MISSION_REQUEST_LIST, then MISSION_REQUEST_INT per item)."""
    target_system, component = link.target
    mav = link.conn.mav
    listing = mav.mission_request_list_encode(target_system, component, MISSION_TYPE_MISSION)
    counted = link.exchange(listing, ["MISSION_COUNT"], None, retries, "list its mission for the read-back")
    items = []
    for seq in range(counted.count):
        request = mav.mission_request_int_encode(target_system, component, seq, MISSION_TYPE_MISSION)
        what = f"send item {seq} for the read-back"
        items.append(link.exchange(request, ["MISSION_ITEM_INT"], seq, retries, what))
    link.send(mav.mission_ack_encode(target_system, component, _ACCEPTED, MISSION_TYPE_MISSION))
    return items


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
