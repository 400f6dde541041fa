"""One MAVLink 2 link over UDP: a socket, its parser and the peer it answers."""
from __future__ import annotations

import logging
import socket

from pymavlink.dialects.v20 import common as mavlink2

from protocol.mavlink_signing import enable_signing

log = logging.getLogger(__name__)


class UdpLink:
    """A UDP MAVLink endpoint bound to ``bind`` that sends to ``remote``.

    Once a packet arrives, replies go to the address it came from (PX4 does the same).
    """

    def __init__(self, name: str, bind: tuple[str, int], remote: tuple[str, int], sysid: int,
                 compid: int = 1, signing_key: bytes | None = None) -> None:
        self.name = name
        self.remote = remote
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.sock.bind(bind)
        self.sock.setblocking(False)
        self.mav = mavlink2.MAVLink(self, srcSystem=sysid, srcComponent=compid)
        self.mav.robust_parsing = True
        if signing_key:
            enable_signing(self.mav, signing_key)
        self.bad_packets = 0
        self.unsigned_rejected = 0
        self.sent = 0
        self.heard = False

    def write(self, buf: bytes) -> None:     # called by pymavlink's send()
        try:
            self.sock.sendto(buf, self.remote)
            self.sent += 1
        except OSError:                      # nobody listening yet: UDP, so fine
            pass

    def send(self, msg) -> None:
        self.mav.send(msg)

    def receive(self) -> list:
        """Every valid message waiting on the socket; bad bytes are counted."""
        out = []
        while True:
            try:
                data, addr = self.sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                return out
            except OSError:                  # ICMP port unreachable from an earlier send
                continue
            try:
                msgs = self.mav.parse_buffer(data) or []
            except Exception as exc:         # pymavlink raises on some malformed input
                self.bad_packets += 1
                log.debug("%s: unparsable packet from %s: %s", self.name, addr, exc)
                continue
            for m in msgs:
                if m.get_type() == "BAD_DATA":
                    if "signature" in str(getattr(m, "reason", "")):
                        self.unsigned_rejected += 1
                    else:
                        self.bad_packets += 1
                    continue
                self.remote = addr
                self.heard = True
                out.append(m)

    def fileno(self) -> int:
        return self.sock.fileno()

    def close(self) -> None:
        self.sock.close()
