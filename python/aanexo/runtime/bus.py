"""The CAN side of the runtime, through python-can: any adapter it supports (SocketCAN, PCAN,
Kvaser, slcan/CANable, gs_usb, Vector, and the ``virtual`` and ``udp_multicast`` software buses).

Frames cross to the Rust tick packed as 12-byte records (``<HBB8s``: id, bus index, DLC, data);
the Rust side decodes no reply whose DLC is not 8.

A ``udp_multicast`` bus with ``hop_limit = 0`` (the default here) is a bus between processes of
this machine: it sends and receives on the loopback interface only, so no other host can inject
frames into it (python-can's own socket listens on every interface).
"""

from __future__ import annotations

import ipaddress
import socket
import struct
import sys
import threading
import time
import uuid
from collections.abc import Callable, Sequence

import can

from aanexo import _core
from aanexo.runtime.rig import Bus, RigError

RECORD = struct.Struct("<HBB8s")
assert RECORD.size == _core.RUNTIME_FRAME_RECORD, "the Rust tick packs frames differently"
MAX_RX = 256
_REQUEST_BASE = _core.safety_rules()["request_base"]
REQUESTS = (_REQUEST_BASE + 1, _REQUEST_BASE + 32)  # where requests go: the base + id 1..32


LOOPBACK = "127.0.0.1"
# Linux socket options the socket module may not name.
IP_MULTICAST_ALL = getattr(socket, "IP_MULTICAST_ALL", 49)
SO_BINDTODEVICE = getattr(socket, "SO_BINDTODEVICE", 25)
SO_TIMESTAMPNS = 35  # as python-can's udp_multicast bus asks for its receive time stamps


def open_bus(b: Bus, where: str = "bus") -> can.BusABC:
    """A python-can bus for a rig's ``[bus]``; a failure is a :class:`RigError` in one line.

    A ``udp_multicast`` bus with ``hop_limit = 0`` is kept on this machine's loopback interface
    (:func:`restrict_to_loopback`); it needs an IPv4 group."""
    kwargs = dict(b.options)
    if b.interface not in ("virtual", "udp_multicast"):
        kwargs.setdefault("bitrate", b.bitrate)
    local = False
    if b.interface == "udp_multicast":
        # A software bus between processes of this machine: with python-can's default hop
        # limit its datagrams would leave it. A rig that means the network must say so.
        kwargs.setdefault("hop_limit", 0)
        local = kwargs["hop_limit"] == 0
        if local:
            _check_local_group(b.channel, where)
    try:
        bus = can.Bus(interface=b.interface, channel=b.channel, **kwargs)
    except Exception as e:  # python-can raises many kinds (CanError, OSError, ImportError, ...)
        raise RigError(
            f"{where}: cannot open {b.interface} channel {b.channel}: {str(e).splitlines()[0]}"
        ) from None
    if local:
        try:
            restrict_to_loopback(bus)
        except Exception as e:  # noqa: BLE001 - refuse the bus rather than leave it open
            bus.shutdown()
            raise RigError(
                f"{where}: cannot keep udp_multicast channel {b.channel} on the loopback "
                f"interface: {str(e).splitlines()[0]}"
            ) from None
    return bus


def _check_local_group(channel, where: str) -> None:
    try:
        group = ipaddress.ip_address(str(channel))
    except ValueError:
        group = None
    if isinstance(group, ipaddress.IPv6Address):
        raise RigError(
            f"{where}: udp_multicast channel {channel}: an IPv6 group cannot be kept on this "
            "machine (hop_limit = 0); use an IPv4 group such as 239.74.163.2, or give "
            "options = { hop_limit = 1 } for a bus on the network"
        )
    if group is None or not group.is_multicast:
        raise RigError(
            f"{where}: udp_multicast channel {channel}: expected an IPv4 multicast group "
            "(224.0.0.0/4, such as 239.74.163.2)"
        )


def restrict_to_loopback(bus: can.BusABC) -> None:
    """Replace a python-can IPv4 ``udp_multicast`` bus's socket (bound to every interface and
    joined on the default one) by one that sends and receives on the loopback interface only:
    bound to the group's address (no unicast datagram reaches it), joined on 127.0.0.1 with
    ``IP_MULTICAST_ALL`` off (no group joined elsewhere on the host reaches it), sending through
    127.0.0.1 with a TTL of 0, and on Linux bound to the device ``lo``."""
    mc = getattr(bus, "_multicast", None)
    old = getattr(mc, "_socket", None)
    if mc is None or not isinstance(old, socket.socket) or old.family != socket.AF_INET:
        raise RuntimeError("python-can's udp_multicast bus has no IPv4 socket to restrict")
    group, port = str(mc.group), int(mc.port)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        if hasattr(socket, "SO_REUSEPORT"):
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEPORT, 1)
        sock.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_TTL, 0)
        sock.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_LOOP, 1)
        sock.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_IF, socket.inet_aton(LOOPBACK))
        if sys.platform.startswith("linux"):
            sock.setsockopt(socket.IPPROTO_IP, IP_MULTICAST_ALL, 0)
            try:
                sock.setsockopt(socket.SOL_SOCKET, SO_BINDTODEVICE, b"lo")
            except PermissionError:
                pass  # before Linux 5.7 this needs CAP_NET_RAW; the rest still holds
        if mc.timestamp_nanosecond:
            sock.setsockopt(socket.SOL_SOCKET, SO_TIMESTAMPNS, 1)
        sock.bind((group, port))
        sock.setsockopt(
            socket.IPPROTO_IP,
            socket.IP_ADD_MEMBERSHIP,
            socket.inet_aton(group) + socket.inet_aton(LOOPBACK),
        )
    except BaseException:
        sock.close()
        raise
    mc._socket = sock
    mc._last_send_timeout = None  # the new socket blocks, as python-can's did before a send
    old.close()


def virtual_pair(n: int) -> tuple[list[Bus], list[Bus]]:
    """``n`` private virtual channels (one per rig bus): the runtime's side and the motors'."""
    tag = uuid.uuid4().hex[:8]
    chans = [f"aanexo-sim-{tag}-{k}" for k in range(n)]
    return [Bus("virtual", c) for c in chans], [Bus("virtual", c) for c in chans]


class Frames:
    """The runtime's buses: drain what arrived into one packed buffer; send packed frames."""

    def __init__(self, buses: Sequence[can.BusABC]):
        self.buses = list(buses)
        self.buf = bytearray(RECORD.size * MAX_RX)
        self.sent = 0
        self.received = 0
        self.send_errors = 0

    def drain(self) -> int:
        """Every frame waiting, packed into ``self.buf``; returns how many."""
        n = 0
        for i, bus in enumerate(self.buses):
            while n < MAX_RX:
                msg = bus.recv(timeout=0)
                if msg is None:
                    break
                if msg.is_extended_id or msg.is_remote_frame or msg.is_error_frame:
                    continue
                if REQUESTS[0] <= msg.arbitration_id <= REQUESTS[1]:
                    continue  # requests (our own, on buses that echo them): not feedback
                data = bytes(msg.data)[:8]
                RECORD.pack_into(self.buf, n * RECORD.size, msg.arbitration_id, i, len(data), data)
                n += 1
        self.received += n
        return n

    def send(self, packed: bytes, not_after: float = float("inf")) -> bool:
        """Send the packed frames; stop, and return False, if the clock (``time.perf_counter``)
        passes ``not_after`` before they are all out (the motors may have switched themselves
        off meanwhile: the rest must not go)."""
        for off in range(0, len(packed), RECORD.size):
            if time.perf_counter() > not_after:
                return False
            can_id, bus, _dlc, data = RECORD.unpack_from(packed, off)
            msg = can.Message(arbitration_id=can_id, data=data, is_extended_id=False)
            try:
                self.buses[bus].send(msg)
                self.sent += 1
            except can.CanError:
                # A full transmit queue or a bus-off: the watchdog sees the silence.
                self.send_errors += 1
        return True

    def try_request(self, can_id: int, bus: int, data: bytes) -> bool:
        """:meth:`request` that reports a bus error instead of raising it (the stop path)."""
        try:
            self.request(can_id, bus, data)
            return True
        except can.CanError:
            self.send_errors += 1
            return False

    def request(self, can_id: int, bus: int, data: bytes) -> None:
        self.buses[bus].send(can.Message(arbitration_id=can_id, data=data, is_extended_id=False))

    def collect(
        self, seconds: float, done: Callable[[list], bool] | None = None
    ) -> list[tuple[int, int, bytes]]:
        """Every frame that arrives within ``seconds`` (for the start-up probe), or until
        ``done(frames so far)`` says every expected one is in."""
        out: list[tuple[int, int, bytes]] = []
        end = time.monotonic() + seconds
        while time.monotonic() < end and not (done is not None and done(out)):
            got = False
            for i, bus in enumerate(self.buses):
                msg = bus.recv(timeout=0.002)
                if msg is not None and not msg.is_extended_id:
                    out.append((msg.arbitration_id, i, bytes(msg.data)))
                    got = True
            if not got:
                time.sleep(0.0005)
        return out

    def close(self) -> None:
        for b in self.buses:
            try:
                b.shutdown()
            except Exception:  # noqa: BLE001 - closing must not hide the session's own outcome
                pass


class MotorServer:
    """Simulated motors (a :class:`aanexo._core.SimMotors`) answering on python-can buses, one
    thread per bus, on the session clock ``clock()``. ``on_event`` hears what the motors did
    (a comm-loss trip). With ``clock=None`` the motors' time starts at the first torque command
    they receive (the arm stands still, disturbances included, until a session begins)."""

    def __init__(
        self,
        sim,
        n_motors: int,
        buses: Sequence[can.BusABC],
        clock: Callable[[], float] | None,
        on_event: Callable[[str], None] | None = None,
    ):
        self.sim = sim
        self.n_motors = n_motors
        self.buses = list(buses)
        self.first_torque: float | None = None
        self.clock = clock or self._from_first_torque
        self.on_event = on_event
        self.lock = threading.Lock()
        self.stop_evt = threading.Event()
        self.threads = [
            threading.Thread(target=self._serve, args=(i,), daemon=True, name=f"motors-{i}")
            for i in range(len(self.buses))
        ]
        self.handled = 0
        self._tripped: set[int] = set()
        #: Replies for which ``drop_reply(can_id, data)`` is true are not sent (a motor whose
        #: echo is lost, for tests of the runtime's confirmations).
        self.drop_reply: Callable[[int, bytes], bool] | None = None
        #: Set to a list to record every request the motors receive: ``(time, can_id, data)``.
        self.received: list[tuple[float, int, bytes]] | None = None

    def _from_first_torque(self) -> float:
        t0 = self.first_torque
        return 0.0 if t0 is None else time.perf_counter() - t0

    def start(self) -> MotorServer:
        for t in self.threads:
            t.start()
        return self

    def _serve(self, i: int) -> None:
        bus = self.buses[i]
        while not self.stop_evt.is_set():
            msg = bus.recv(timeout=0.005)
            if self.first_torque is None and msg is not None and msg.data[:1] == b"\xa1":
                self.first_torque = time.perf_counter()
            with self.lock:
                now = self.clock()
                if msg is None or msg.is_extended_id:
                    self.sim.advance(now)
                    reply = None
                else:
                    reply = self.sim.handle(now, msg.arbitration_id, i, bytes(msg.data))
                    self.handled += 1
                    if self.received is not None:
                        self.received.append((now, msg.arbitration_id, bytes(msg.data)))
                self._check_trips()
            if reply is not None and self.drop_reply is not None and self.drop_reply(*reply[::2]):
                reply = None
            if reply is not None:
                can_id, _, data = reply
                try:
                    bus.send(can.Message(arbitration_id=can_id, data=data, is_extended_id=False))
                except can.CanError:
                    pass

    def _check_trips(self) -> None:
        if self.on_event is None:
            return
        for k in range(self.n_motors):
            _, tripped = self.sim.motor_on(k)
            if tripped and k not in self._tripped:
                self._tripped.add(k)
                self.on_event(
                    f"t={self.sim.time:.3f} s: motor {k + 1}: comm-loss protection turned it off"
                )

    def stop(self) -> None:
        self.stop_evt.set()
        for t in self.threads:
            t.join(timeout=1.0)
        for b in self.buses:
            b.shutdown()
