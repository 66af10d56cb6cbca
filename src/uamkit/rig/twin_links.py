"""The hardware's side of the links, for the twin: what a stock Crazyflie answers over cflib's
UDP link, what Dynamixel servos answer on a serial port (a pseudo-terminal here), and what an
OptiTrack server streams over NatNet (unicast). Each speaks the wire format its client library
reads; the packet framing and checksums of Protocol 2.0 are the Dynamixel SDK's own functions.
"""

from __future__ import annotations

import contextlib
import os
import socket
import struct
import threading
import zlib
from dataclasses import dataclass, field

import numpy as np

from uamkit.rig import timebase

# CRTP ports and channels (the Crazyflie's radio protocol)
PORT_CONSOLE, PORT_PARAM, PORT_COMMANDER, PORT_MEM, PORT_LOG = 0x0, 0x2, 0x3, 0x4, 0x5
PORT_GENERIC, PORT_PLATFORM, PORT_LINK = 0x7, 0xD, 0xF
PROTOCOL_VERSION = 7
LOG_TOC = [(0x07, "pm", "vbat"), (0x01, "pm", "state")]  # (type, group, name)
PARAM_TOC = [(0x48, "uamkit", "twin")]  # uint8, read-only
FIRMWARE_TIMEOUT_S = 0.5  # the stock commander's watchdog: no setpoint this long, no thrust


def _header(port: int, channel: int) -> int:
    return (port & 0x0F) << 4 | 0x0C | (channel & 0x03)


def _toc_crc(toc: list[tuple[int, str, str]]) -> int:
    return zlib.crc32(repr(toc).encode())


@dataclass
class Setpoint:
    """The latest commander setpoint of one quadcopter."""

    roll: float = 0.0  # rad
    pitch: float = 0.0  # rad
    thrust: int = 0
    t: float = -1.0  # its arrival (the rig's time); -1: none yet


@dataclass
class _LogBlock:
    ids: list[int]
    period_s: float = 0.1
    next_t: float = 0.0
    running: bool = False


class CrazyflieServer:
    """One quadcopter's firmware side on ``udp://127.0.0.1:port``: the connection set-up
    (link service, protocol version, log and parameter tables, memories), commander setpoints
    in, the console and the battery log (``pm.vbat``) out."""

    def __init__(self, index: int, host: str, port: int, battery_v: float = 4.05):
        self.index = index
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind((host, port))
        self.sock.setblocking(False)
        self.peer: tuple[str, int] | None = None
        self.setpoint = Setpoint()
        self.battery_v = battery_v
        self.blocks: dict[int, _LogBlock] = {}
        self.setpoints_received = 0
        self.greeted = False

    def _send(self, port: int, channel: int, data: bytes) -> None:
        if self.peer is not None:
            self.sock.sendto(bytes([_header(port, channel)]) + data, self.peer)

    def console(self, text: str) -> None:
        """Print on the quadcopter's console (CRTP console packets of at most 30 bytes)."""
        raw = text.encode()
        for k in range(0, len(raw), 30):
            self._send(PORT_CONSOLE, 0, raw[k : k + 30])

    def poll(self, now: float) -> None:
        """Answer every packet waiting, then send the log blocks that are due."""
        while True:
            try:
                data, addr = self.sock.recvfrom(256)
            except (BlockingIOError, ConnectionResetError):
                break
            self.peer = addr
            if data:
                self._handle(data[0], data[1:], now)
        for bid, b in self.blocks.items():
            if b.running and now >= b.next_t:
                b.next_t = now + b.period_s
                ms = int(now * 1000) & 0xFFFFFF
                values = b"".join(self._log_value(i) for i in b.ids)
                self._send(PORT_LOG, 2, bytes([bid]) + ms.to_bytes(3, "little") + values)

    def _log_value(self, ident: int) -> bytes:
        if ident == 0:
            return struct.pack("<f", self.battery_v)
        return struct.pack("<B", 0)

    def _handle(self, header: int, data: bytes, now: float) -> None:
        port, channel = header >> 4, header & 0x03
        if header == 0xFF:  # a scan's null packet
            self.sock.sendto(b"\xff", self.peer)  # type: ignore[arg-type]
        elif port == PORT_LINK and channel == 1:
            self._send(PORT_LINK, 1, b"Bitcraze Crazyflie")
        elif port == PORT_PLATFORM and channel == 1 and data[:1] == b"\x00":
            self._send(PORT_PLATFORM, 1, bytes([0, PROTOCOL_VERSION]))
        elif port == PORT_MEM and channel == 0 and data[:1] == b"\x01":
            self._send(PORT_MEM, 0, bytes([1, 0]))  # no memories
        elif port in (PORT_LOG, PORT_PARAM) and channel == 0:
            self._toc(port, data)
        elif port == PORT_LOG and channel == 1:
            self._log_settings(data, now)
        elif port == PORT_PARAM and channel == 1 and len(data) >= 2:
            self._send(PORT_PARAM, 1, data[:2] + b"\x00\x01")  # id, status, value
        elif port == PORT_COMMANDER and len(data) >= 14:
            roll, pitch, _yawrate, thrust = struct.unpack("<fffH", data[:14])
            # cflib sends the pitch negated, as the stock firmware's legacy commander expects
            self.setpoint = Setpoint(np.radians(roll), -np.radians(pitch), thrust, now)
            self.setpoints_received += 1
            if not self.greeted:
                self.greeted = True
                self.console(f"uamkit twin: quadcopter {self.index} armed\n")
        elif port == PORT_GENERIC and data[:1] == b"\x00":  # stop
            self.setpoint = Setpoint(0.0, 0.0, 0, now)

    def _toc(self, port: int, data: bytes) -> None:
        toc = LOG_TOC if port == PORT_LOG else PARAM_TOC
        if data[:1] == b"\x03":  # info, version 2
            self._send(port, 0, struct.pack("<BHIBB", 3, len(toc), _toc_crc(toc), 16, 32))
        elif data[:1] == b"\x02" and len(data) >= 3:  # item, version 2
            ident = struct.unpack("<H", data[1:3])[0]
            if ident < len(toc):
                kind, group, name = toc[ident]
                body = bytes([kind]) + group.encode() + b"\0" + name.encode() + b"\0"
                self._send(port, 0, data[:3] + body)

    def _log_settings(self, data: bytes, now: float) -> None:
        cmd = data[0]
        if cmd == 5:  # reset
            self.blocks.clear()
            self._send(PORT_LOG, 1, bytes([5, 0, 0]))
        elif cmd in (6, 7) and len(data) >= 2:  # create / append a block (version 2)
            bid = data[1]
            block = self.blocks.setdefault(bid, _LogBlock([]))
            for k in range(2, len(data) - 2, 3):
                block.ids.append(struct.unpack("<H", data[k + 1 : k + 3])[0])
            self._send(PORT_LOG, 1, bytes([cmd, bid, 0]))
        elif cmd == 3 and len(data) >= 3 and data[1] in self.blocks:  # start
            b = self.blocks[data[1]]
            b.period_s, b.next_t, b.running = 0.01 * max(data[2], 1), now, True
            self._send(PORT_LOG, 1, bytes([3, data[1], 0]))
        elif cmd in (2, 4) and len(data) >= 2:  # delete, stop
            if data[1] in self.blocks:
                self.blocks[data[1]].running = False
                if cmd == 2:
                    del self.blocks[data[1]]
            self._send(PORT_LOG, 1, bytes([cmd, data[1], 0]))

    def thrust_command(self, now: float) -> Setpoint:
        """The setpoint in force: none for FIRMWARE_TIMEOUT_S means no thrust."""
        sp = self.setpoint
        if sp.t < 0 or now - sp.t > FIRMWARE_TIMEOUT_S:
            return Setpoint(0.0, 0.0, 0, sp.t)
        return sp

    def close(self) -> None:
        self.sock.close()


# Dynamixel Protocol 2.0
INST_PING, INST_READ, INST_WRITE, INST_STATUS = 0x01, 0x02, 0x03, 0x55
INST_SYNC_READ, INST_SYNC_WRITE = 0x82, 0x83
MODEL_XM430_W350 = 1020


@dataclass
class ServoState:
    """One servo's control table (the X series' layout)."""

    table: bytearray = field(default_factory=lambda: bytearray(256))

    def get(self, addr: int, n: int) -> int:
        return int.from_bytes(self.table[addr : addr + n], "little", signed=n == 4)

    def set(self, addr: int, n: int, value: int) -> None:
        self.table[addr : addr + n] = int(value).to_bytes(n, "little", signed=n == 4)


class ServoServer:
    """Dynamixel servos behind a pseudo-terminal that the Dynamixel SDK opens as a serial
    port (linked at ``link_path``): ping, read, write, sync read and sync write."""

    def __init__(self, ids: list[int], link_path: str):
        from dynamixel_sdk.protocol2_packet_handler import Protocol2PacketHandler

        self.ph = Protocol2PacketHandler()
        self.servos = {i: ServoState() for i in ids}
        for s in self.servos.values():
            s.set(0, 2, MODEL_XM430_W350)
            s.set(144, 2, 120)  # present input voltage, 0.1 V
        self.lock = threading.Lock()
        self.master, slave = os.openpty()
        self.slave_name = os.ttyname(slave)
        self._slave = slave
        self.link_path = link_path
        if os.path.lexists(link_path):
            os.unlink(link_path)
        os.symlink(self.slave_name, link_path)
        self._stop = False
        self._buf = bytearray()
        self.thread = threading.Thread(target=self._serve, daemon=True)
        self.thread.start()

    def _crc(self, packet: list[int]) -> int:
        return self.ph.updateCRC(0, packet, len(packet))

    def _status(self, ident: int, params: list[int], error: int = 0) -> bytes:
        length = len(params) + 4
        pkt = [0xFF, 0xFF, 0xFD, 0x00, ident, length & 0xFF, length >> 8, INST_STATUS, error]
        pkt += [*params, 0, 0]
        pkt = self.ph.addStuffing(pkt)
        crc = self._crc(pkt[:-2])
        pkt[-2:] = [crc & 0xFF, crc >> 8]
        return bytes(pkt)

    def _serve(self) -> None:
        import select

        while not self._stop:
            ready, _, _ = select.select([self.master], [], [], 0.05)
            if not ready:
                continue
            try:
                self._buf += os.read(self.master, 1024)
            except OSError:
                return
            while self._next_packet():
                pass

    def _next_packet(self) -> bool:
        buf = self._buf
        start = buf.find(b"\xff\xff\xfd\x00")
        if start < 0:
            del buf[:-3]
            return False
        del buf[:start]
        if len(buf) < 7:
            return False
        length = buf[5] | buf[6] << 8
        if len(buf) < 7 + length:
            return False
        pkt = list(buf[: 7 + length])
        del buf[: 7 + length]
        crc = self._crc(pkt[:-2])
        if pkt[-2:] != [crc & 0xFF, crc >> 8]:
            return True  # corrupt: no answer, as a servo would do
        pkt = self.ph.removeStuffing(pkt)
        length = pkt[5] | pkt[6] << 8
        self._execute(pkt[4], pkt[7], pkt[8 : 7 + length - 2])
        return True

    def _execute(self, ident: int, inst: int, p: list[int]) -> None:
        out = b""
        with self.lock:
            if inst == INST_PING and ident in self.servos:
                out = self._status(ident, [MODEL_XM430_W350 & 0xFF, MODEL_XM430_W350 >> 8, 45])
            elif inst == INST_READ and ident in self.servos and len(p) >= 4:
                addr, n = p[0] | p[1] << 8, p[2] | p[3] << 8
                out = self._status(ident, list(self.servos[ident].table[addr : addr + n]))
            elif inst == INST_WRITE and ident in self.servos and len(p) >= 2:
                addr = p[0] | p[1] << 8
                self.servos[ident].table[addr : addr + len(p) - 2] = bytes(p[2:])
                out = self._status(ident, [])
            elif inst == INST_SYNC_WRITE and len(p) >= 4:
                addr, n = p[0] | p[1] << 8, p[2] | p[3] << 8
                for k in range(4, len(p) - n, n + 1):
                    if p[k] in self.servos:
                        self.servos[p[k]].table[addr : addr + n] = bytes(p[k + 1 : k + 1 + n])
            elif inst == INST_SYNC_READ and len(p) >= 4:
                addr, n = p[0] | p[1] << 8, p[2] | p[3] << 8
                for i in p[4:]:
                    if i in self.servos:
                        out += self._status(i, list(self.servos[i].table[addr : addr + n]))
        if out:
            os.write(self.master, out)

    def close(self) -> None:
        self._stop = True
        self.thread.join(timeout=1.0)
        for fd in (self.master, self._slave):
            with contextlib.suppress(OSError):
                os.close(fd)
        if os.path.islink(self.link_path):
            os.unlink(self.link_path)


class NatNetServer:
    """An OptiTrack server's NatNet stream (protocol 3.1, unicast): server info on connect,
    then a frame of data with the platform's rigid body to every client that connected."""

    NAT_CONNECT, NAT_SERVERINFO, NAT_FRAMEOFDATA, NAT_KEEPALIVE = 0, 1, 7, 10

    def __init__(self, host: str, command_port: int, rigid_body_id: int):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.sock.bind((host, command_port))
        self.sock.setblocking(False)
        self.clients: set[tuple[str, int]] = set()
        self.rigid_body_id = rigid_body_id
        self.frame = 0

    def poll(self) -> None:
        while True:
            try:
                data, addr = self.sock.recvfrom(1024)
            except (BlockingIOError, ConnectionResetError):
                return
            if len(data) >= 4 and struct.unpack("<H", data[:2])[0] == self.NAT_CONNECT:
                self.clients.add(addr)
                name = b"uamkit twin".ljust(256, b"\0")
                body = name + bytes([1, 0, 0, 0]) + bytes([3, 1, 0, 0])
                self.sock.sendto(struct.pack("<HH", self.NAT_SERVERINFO, len(body)) + body, addr)

    def send(self, p: np.ndarray, q_xyzw: np.ndarray, valid: bool = True) -> None:
        """One frame with the rigid body at position ``p`` and orientation ``q_xyzw``."""
        self.frame += 1
        rb = struct.pack("<I3f4ffH", self.rigid_body_id, *p, *q_xyzw, 0.0, 1 if valid else 0)
        body = struct.pack("<III", self.frame, 0, 0)  # prefix; no marker sets, no unlabeled
        body += struct.pack("<I", 1) + rb
        body += struct.pack("<III", 0, 0, 0)  # skeletons, labeled markers, force plates
        body += struct.pack("<I", 0)  # devices
        t = timebase.now()
        stamp = int(t * 1e9)
        body += struct.pack("<IIdQQQH", 0, 0, t, stamp, stamp, stamp, 0)
        packet = struct.pack("<HH", self.NAT_FRAMEOFDATA, len(body)) + body
        for c in list(self.clients):
            try:
                self.sock.sendto(packet, c)
            except OSError:
                self.clients.discard(c)

    def close(self) -> None:
        self.sock.close()
