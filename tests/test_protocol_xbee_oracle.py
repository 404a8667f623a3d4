"""digi-xbee 1.5.0 as an independent oracle for protocol/xbee.py, in both API modes.

Each frame type: fields drawn by hypothesis are (a) built by us, framed, and parsed by
digi-xbee to the same fields, and (b) built by digi-xbee, framed by it, and read + decoded
by us to the same fields.  digi-xbee quirks (../shared/reference/hardware.md §4):
``build_frame`` needs unescaped input (we unescape with its own ``unescape_data``) and has
no TX64/TX16 branch (those go through ``TX64Packet.create_packet`` / ``TX16Packet``).
Status fields take the codes digi-xbee's enums know, since it maps bytes to enum members.
"""

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from digi.xbee.models.address import XBee16BitAddress, XBee64BitAddress
from digi.xbee.models.mode import OperatingMode
from digi.xbee.models.status import ATCommandStatus, DiscoveryStatus, ModemStatus, TransmitStatus
from digi.xbee.packets import common, raw
from digi.xbee.packets.base import XBeeAPIPacket
from digi.xbee.packets.factory import build_frame

from actimap.protocol import xbee

EXAMPLES = 80

u8 = st.integers(0, 0xFF)
u16 = st.integers(0, 0xFFFF)
u64 = st.integers(0, 2 ** 64 - 1)
rf_data = st.binary(min_size=0, max_size=100)
at_name = st.sampled_from([b"DH", b"DL", b"MY", b"NI", b"AP", b"NP", b"SM", b"ID", b"CH"])
tx_status_code = st.sampled_from([s.code for s in TransmitStatus])
modem_code = st.sampled_from([s.code for s in ModemStatus])
at_status_code = st.sampled_from([s.code for s in ATCommandStatus if s.code <= 4])
discovery_code = st.sampled_from([s.code for s in DiscoveryStatus])


def a64(value):
    return XBee64BitAddress(bytearray(value.to_bytes(8, "big")))


def a16(value):
    return XBee16BitAddress(bytearray(value.to_bytes(2, "big")))


def addr(address):
    return int.from_bytes(bytes(address.address), "big")


def data_of(value):
    return bytes(value) if value is not None else b""


# name -> (hypothesis fields, our frame-data builder, digi packet builder, digi -> fields)
TYPES = {
    "tx64": (
        st.fixed_dictionaries({"frame_id": u8, "dest64": u64, "options": u8, "data": rf_data}),
        lambda f: xbee.tx64(f["frame_id"], f["dest64"], f["data"], options=f["options"]),
        lambda f: raw.TX64Packet(f["frame_id"], a64(f["dest64"]), f["options"],
                                 bytearray(f["data"])),
        lambda p: {"frame_id": p.frame_id, "dest64": addr(p.x64bit_dest_addr),
                   "options": p.transmit_options, "data": data_of(p.rf_data)}),
    "tx16": (
        st.fixed_dictionaries({"frame_id": u8, "dest16": u16, "options": u8, "data": rf_data}),
        lambda f: xbee.tx16(f["frame_id"], f["dest16"], f["data"], options=f["options"]),
        lambda f: raw.TX16Packet(f["frame_id"], a16(f["dest16"]), f["options"],
                                 bytearray(f["data"])),
        lambda p: {"frame_id": p.frame_id, "dest16": addr(p.x16bit_dest_addr),
                   "options": p.transmit_options, "data": data_of(p.rf_data)}),
    "rx64": (
        st.fixed_dictionaries({"src64": u64, "rssi_dbm": st.integers(-255, 0), "options": u8,
                               "data": rf_data}),
        lambda f: xbee.rx64(f["src64"], f["rssi_dbm"], f["data"], options=f["options"]),
        lambda f: raw.RX64Packet(a64(f["src64"]), -f["rssi_dbm"], f["options"],
                                 bytearray(f["data"])),
        lambda p: {"src64": addr(p.x64bit_source_addr), "rssi_dbm": -p.rssi,
                   "options": p.receive_options, "data": data_of(p.rf_data)}),
    "rx16": (
        st.fixed_dictionaries({"src16": u16, "rssi_dbm": st.integers(-255, 0), "options": u8,
                               "data": rf_data}),
        lambda f: xbee.rx16(f["src16"], f["rssi_dbm"], f["data"], options=f["options"]),
        lambda f: raw.RX16Packet(a16(f["src16"]), -f["rssi_dbm"], f["options"],
                                 bytearray(f["data"])),
        lambda p: {"src16": addr(p.x16bit_source_addr), "rssi_dbm": -p.rssi,
                   "options": p.receive_options, "data": data_of(p.rf_data)}),
    "tx_status": (
        st.fixed_dictionaries({"frame_id": u8, "status": tx_status_code}),
        lambda f: xbee.tx_status(f["frame_id"], f["status"]),
        lambda f: raw.TXStatusPacket(f["frame_id"], TransmitStatus.get(f["status"])),
        lambda p: {"frame_id": p.frame_id, "status": p.transmit_status.code}),
    "transmit_request": (
        st.fixed_dictionaries({"frame_id": u8, "dest64": u64, "dest16": u16, "radius": u8,
                               "options": u8, "data": rf_data}),
        lambda f: xbee.transmit_request(f["frame_id"], f["dest64"], f["data"],
                                        dest16=f["dest16"], radius=f["radius"],
                                        options=f["options"]),
        lambda f: common.TransmitPacket(f["frame_id"], a64(f["dest64"]), a16(f["dest16"]),
                                        f["radius"], f["options"], bytearray(f["data"])),
        lambda p: {"frame_id": p.frame_id, "dest64": addr(p.x64bit_dest_addr),
                   "dest16": addr(p.x16bit_dest_addr), "radius": p.broadcast_radius,
                   "options": p.transmit_options, "data": data_of(p.rf_data)}),
    "receive_packet": (
        st.fixed_dictionaries({"src64": u64, "src16": u16, "options": u8, "data": rf_data}),
        lambda f: xbee.receive_packet(f["src64"], f["src16"], f["data"], options=f["options"]),
        lambda f: common.ReceivePacket(a64(f["src64"]), a16(f["src16"]), f["options"],
                                       bytearray(f["data"])),
        lambda p: {"src64": addr(p.x64bit_source_addr), "src16": addr(p.x16bit_source_addr),
                   "options": p.receive_options, "data": data_of(p.rf_data)}),
    "transmit_status": (
        st.fixed_dictionaries({"frame_id": u8, "dest16": u16, "retries": u8,
                               "delivery_status": tx_status_code,
                               "discovery_status": discovery_code}),
        lambda f: xbee.transmit_status(f["frame_id"], f["dest16"], f["retries"],
                                       f["delivery_status"], f["discovery_status"]),
        lambda f: common.TransmitStatusPacket(f["frame_id"], a16(f["dest16"]), f["retries"],
                                              TransmitStatus.get(f["delivery_status"]),
                                              DiscoveryStatus.get(f["discovery_status"])),
        lambda p: {"frame_id": p.frame_id, "dest16": addr(p.x16bit_dest_addr),
                   "retries": p.transmit_retry_count, "delivery_status": p.transmit_status.code,
                   "discovery_status": p.discovery_status.code}),
    "at_command": (
        st.fixed_dictionaries({"frame_id": u8, "command": at_name,
                               "parameter": st.binary(max_size=20)}),
        lambda f: xbee.at_command(f["frame_id"], f["command"], f["parameter"]),
        lambda f: common.ATCommPacket(f["frame_id"], f["command"].decode(),
                                      bytearray(f["parameter"]) or None),
        lambda p: {"frame_id": p.frame_id, "command": p.command.encode(),
                   "parameter": data_of(p.parameter)}),
    "at_response": (
        st.fixed_dictionaries({"frame_id": u8, "command": at_name, "status": at_status_code,
                               "value": st.binary(max_size=20)}),
        lambda f: xbee.at_response(f["frame_id"], f["command"], f["status"], f["value"]),
        lambda f: common.ATCommResponsePacket(f["frame_id"], f["command"].decode(),
                                              ATCommandStatus.get(f["status"]),
                                              bytearray(f["value"]) or None),
        lambda p: {"frame_id": p.frame_id, "command": p.command.encode(),
                   "status": p.status.code, "value": data_of(p.command_value)}),
    "modem_status": (
        st.fixed_dictionaries({"status": modem_code}),
        lambda f: xbee.modem_status(f["status"]),
        lambda f: common.ModemStatusPacket(ModemStatus.get(f["status"])),
        lambda p: {"status": p.modem_status.code}),
}

# 0x00 and 0x01 have no branch in build_frame: parse them with their own classes.
_DIRECT = {xbee.TX64: raw.TX64Packet, xbee.TX16: raw.TX16Packet}


def digi_parse(wire, escaped):
    """digi-xbee's reading of one complete frame we put on the wire."""
    mode = OperatingMode.ESCAPED_API_MODE if escaped else OperatingMode.API_MODE
    frame = XBeeAPIPacket.unescape_data(bytearray(wire)) if escaped else bytearray(wire)
    cls = _DIRECT.get(frame[3])
    if cls is not None:
        return cls.create_packet(frame, mode)
    return build_frame(frame, mode)


def our_fields(frame):
    return dict(zip(frame.FIELDS, frame.fields()))


@pytest.mark.parametrize("escaped", [False, True], ids=["api1", "api2"])
@pytest.mark.parametrize("name", sorted(TYPES))
def test_digi_parses_our_frames(name, escaped):
    fields_st, ours, _, digi_fields = TYPES[name]

    @settings(max_examples=EXAMPLES, deadline=None, derandomize=True)
    @given(fields_st)
    def check(fields):
        wire = xbee.encode(ours(fields), escaped)
        assert digi_fields(digi_parse(wire, escaped)) == fields

    check()


@pytest.mark.parametrize("escaped", [False, True], ids=["api1", "api2"])
@pytest.mark.parametrize("name", sorted(TYPES))
def test_we_parse_digi_frames(name, escaped):
    fields_st, _, digis, _ = TYPES[name]

    @settings(max_examples=EXAMPLES, deadline=None, derandomize=True)
    @given(fields_st, st.binary(max_size=8).filter(lambda g: 0x7E not in g))
    def check(fields, garbage):
        wire = bytes(digis(fields).output(escaped=escaped))
        reader = xbee.FrameReader(escaped)
        frames = reader.feed(garbage + wire)
        assert len(frames) == 1
        assert our_fields(xbee.decode(frames[0])) == fields
        assert reader.garbage_bytes == len(garbage)

    check()


def test_escaped_digi_frame_is_not_readable_unescaped():
    """Mode matters: an AP=2 frame with escaped bytes read as AP=1 fails its checksum."""
    wire = bytes(raw.RX16Packet(a16(0x7E7D), 40, 0, bytearray(b"\x11\x13")).output(escaped=True))
    reader = xbee.FrameReader(escaped=False)
    assert reader.feed(wire) == []
    assert reader.bad_checksum + reader.pending_bytes() > 0
    assert xbee.FrameReader(escaped=True).feed(wire) == [
        xbee.rx16(0x7E7D, -40, b"\x11\x13")]
