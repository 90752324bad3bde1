"""Sequence numbers per destination (flightstack/mavlink/framing.py, links.py): frames encoded
once get consecutive sequence numbers per destination, with valid CRCs and, with a key, valid
signatures, as pymavlink's own parser checks them."""
import os

os.environ.setdefault("MAVLINK20", "1")

from pymavlink.dialects.v20 import common as M  # noqa: E402

from flightstack.mavlink.framing import Signer, restamp  # noqa: E402
from flightstack.mavlink.links import Link  # noqa: E402


def _frames():
    enc = M.MAVLink(None, srcSystem=1, srcComponent=1)
    msgs = [M.MAVLink_attitude_message(1000, 0.1, 0.2, 0.3, 0.01, 0.02, 0.03),
            M.MAVLink_heartbeat_message(2, 12, 1, 0, 3, 3),
            M.MAVLink_statustext_message(6, b"hello", 0, 0)]
    return msgs, b"".join(m.pack(enc) for m in msgs)


def test_restamp_matches_pymavlink_and_wraps_modulo_256():
    msgs, data = _frames()
    out, nxt = restamp(data, 254)
    assert nxt == 1
    rx = M.MAVLink(None)
    got = rx.parse_buffer(out)
    assert [(m.get_type(), m.get_seq()) for m in got] == [("ATTITUDE", 254), ("HEARTBEAT", 255), ("STATUSTEXT", 0)]
    enc = M.MAVLink(None, srcSystem=1, srcComponent=1)
    enc.seq = 254
    first = msgs[0].pack(enc)
    assert out[:len(first)] == first                    # byte for byte what pymavlink packs


def test_restamp_signs_and_a_wrong_key_is_refused():
    _, data = _frames()
    key = bytes(range(32))
    out, _ = restamp(data, 7, Signer(key, 1000))
    ok = M.MAVLink(None)
    ok.signing.secret_key = key
    got = ok.parse_buffer(out)
    assert [(m.get_seq(), m.get_signed()) for m in got] == [(7, True), (8, True), (9, True)]
    bad = M.MAVLink(None)
    bad.signing.secret_key = bytes(32)
    bad.robust_parsing = True
    assert [m.get_type() for m in bad.parse_buffer(out) or []] != ["ATTITUDE", "HEARTBEAT", "STATUSTEXT"]
    again, _ = restamp(out, 3)                          # a signed frame re-stamped unsigned
    assert [(m.get_seq(), m.get_signed()) for m in M.MAVLink(None).parse_buffer(again)] == \
        [(3, False), (4, False), (5, False)]


def test_each_destination_of_a_link_counts_its_own_frames():
    import socket
    rx = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(2)]
    for s in rx:
        s.bind(("127.0.0.1", 0))
        s.settimeout(2.0)
    a, b = (s.getsockname() for s in rx)
    link = Link.open(f"udpout:127.0.0.1:{a[1]}", {})
    try:
        _, data = _frames()
        link.peers.heard(b, 0.0)
        for _ in range(100):
            link.send(data, 0.0)                        # to both
            link.send_to(b, data)                       # a reply to b only
        seqs = {}
        for name, s in (("a", rx[0]), ("b", rx[1])):
            parser = M.MAVLink(None)
            out = []
            while True:
                try:
                    pkt, _ = s.recvfrom(4096)
                except socket.timeout:
                    break
                out += [m.get_seq() for m in parser.parse_buffer(pkt) or []]
                if len(out) >= (300 if name == "a" else 600):
                    break
            seqs[name] = out
        assert seqs["a"] == [i % 256 for i in range(300)]
        assert seqs["b"] == [i % 256 for i in range(600)]
    finally:
        link.close()
        for s in rx:
            s.close()
