"""Hostile but well-formed MAVLink for every message the firmware handles: CRC-valid MAVLink 2 frames whose fields
are NaN, ±inf, huge, negative, out-of-range enums, for this system, for another or broadcast, and truncated
payloads (which MAVLink 2 zero-fills). None may make a handler raise: a handler exception is a bug of the firmware,
counted apart from malformed input (``handler_errors``), never hidden among the garbage."""

from __future__ import annotations

import math
import random
import re
import struct

import pytest
from pymavlink.dialects.v20 import common as mavlink
from pymavlink.generator.mavcrc import x25crc

from interfaces.datagram import MemoryNetwork
from vehicle_fw.mavlink_endpoint import _HANDLERS
from vehicle_fw.node import FirmwareNode
from vehicle_fw.params import ParameterStore

SYSID = 1
ROUNDS = 400  # hostile packets per message type (a local run with 5000 found nothing more)
GCS = ("127.0.0.1", 14550)
FLOATS = (math.nan, math.inf, -math.inf, 3.4e38, -3.4e38, 1e-45, -1.0, 0.0, 1.0, 1e6)
INTS = {  # struct code → (min, max)
    "b": (-128, 127), "B": (0, 255), "h": (-(1 << 15), (1 << 15) - 1), "H": (0, (1 << 16) - 1),
    "i": (-(1 << 31), (1 << 31) - 1), "I": (0, (1 << 32) - 1),
    "q": (-(1 << 63), (1 << 63) - 1), "Q": (0, (1 << 64) - 1),
}  # fmt: skip
TARGETS = (SYSID, SYSID, 0, 7, 255)  # mostly for us, so the handlers run past their target checks
# the commands the firmware acts on: COMMAND_LONG / COMMAND_INT ask for one of them three times in four
COMMANDS = tuple(getattr(mavlink, f"MAV_CMD_{c}") for c in (
    "COMPONENT_ARM_DISARM", "DO_SET_MODE", "NAV_LAND", "DO_GRIPPER", "DO_SET_ACTUATOR", "DO_SET_RELAY",
    "SET_MESSAGE_INTERVAL", "GET_MESSAGE_INTERVAL", "REQUEST_MESSAGE", "REQUEST_AUTOPILOT_CAPABILITIES",
))  # fmt: skip


def _class(name: str):
    return getattr(mavlink, f"MAVLink_{name.lower()}_message")


def hostile_payload(cls, rng: random.Random) -> bytes:
    """A payload in the message's wire layout with a hostile value in every field."""
    targets = {i for i, f in enumerate(cls.ordered_fieldnames) if f in ("target_system", "target_component")}
    command = cls.ordered_fieldnames.index("command") if "command" in cls.ordered_fieldnames else -1
    values = []
    field = 0
    for count, code in re.findall(r"(\d*)([a-zA-Z])", cls.unpacker.format):
        n = int(count or 1)
        if code == "s":  # a char array: random bytes, sometimes with no terminator, sometimes UTF-8 garbage
            values.append(bytes(rng.getrandbits(8) for _ in range(n)))
            field += 1
            continue
        for _ in range(n):
            if code in "fd":
                values.append(rng.choice(FLOATS))
            elif field in targets:
                values.append(rng.choice(TARGETS))
            elif field == command and rng.random() < 0.75:
                values.append(rng.choice(COMMANDS))
            else:
                lo, hi = INTS[code]
                values.append(rng.choice((lo, hi, 0, 1, rng.randint(lo, hi))))
        field += 1
    return struct.pack(cls.unpacker.format, *values)


def v2_frame(msgid: int, payload: bytes, crc_extra: int, seq: int) -> bytes:
    header = struct.pack("<BBBBBBBHB", 0xFD, len(payload), 0, 0, seq & 0xFF, 255, 190, msgid & 0xFFFF, msgid >> 16)
    crc = x25crc(header[1:] + payload)
    crc.accumulate(bytes([crc_extra]))
    return header + payload + struct.pack("<H", crc.crc)


@pytest.fixture
def node(tmp_path):
    net = MemoryNetwork()
    params = ParameterStore({"MAV_SYS_ID": SYSID}, tmp_path / "params.yaml")
    mav, hil = net.bind(("127.0.0.1", 14581)), net.bind(("127.0.0.1", 0))
    return FirmwareNode(params, SYSID, mav, hil, [("127.0.0.1", 14541), GCS], ("127.0.0.1", 4561), lockstep=True)


@pytest.mark.parametrize("name", sorted(_HANDLERS))
def test_hostile_fields_of_a_handled_message_never_make_its_handler_raise(node, name):
    cls = _class(name)
    rng = random.Random(name)
    ep = node.endpoint
    for k in range(ROUNDS):
        payload = hostile_payload(cls, rng)
        if k % 4 == 3:  # truncated: MAVLink 2 receivers zero-fill the missing tail
            payload = payload[: rng.randint(1, len(payload))]
        frame = v2_frame(cls.id, payload, cls.crc_extra, k)
        ep.inbuf[: len(frame)] = frame
        ep.handle(len(frame), GCS)  # the process's path: the compiled setpoint parser first, then pymavlink
        ep.service(0.01 * k)  # whatever a packet changed must also survive the telemetry it causes
    assert ep.handler_errors == 0
    assert ep.rx_messages > 0  # the frames were parsed as the message, not dropped as garbage


def test_the_endpoint_still_answers_after_the_hostile_packets(node):
    ep = node.endpoint
    rng = random.Random(3)
    for name in sorted(_HANDLERS):
        cls = _class(name)
        for k in range(50):
            ep.handle_datagram(v2_frame(cls.id, hostile_payload(cls, rng), cls.crc_extra, k), GCS)
    sent = []
    ep.sock = type("Capture", (), {"sendto": lambda _self, data, addr: sent.append((data, addr)) or len(data)})()
    request = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    ep.handle_datagram(request.param_request_read_encode(SYSID, 1, b"VEH_MASS", -1).pack(request), GCS)
    parser = mavlink.MAVLink(None)
    replies = [m for data, addr in sent if addr == GCS for m in (parser.parse_buffer(data) or [])]
    values = [m for m in replies if m.get_type() == "PARAM_VALUE" and m.param_id == "VEH_MASS"]
    assert values and abs(values[0].param_value - 0.75) < 1e-6
    assert ep.handler_errors == 0
