"""A machine-local ``udp_multicast`` bus (``hop_limit = 0``) hears only this machine: its socket
is bound to the group on the loopback interface, two such buses still talk, and a datagram from
another interface's address (multicast or unicast) never reaches it. Every test ends the buses
and sockets it opens."""

from __future__ import annotations

import random
import socket
import struct
import time

import can
import pytest
from can.interfaces.udp_multicast.utils import pack_message

from aanexo.runtime.bus import IP_MULTICAST_ALL, SO_BINDTODEVICE, open_bus
from aanexo.runtime.rig import Bus, RigError


def group_and_port() -> tuple[str, int]:
    # Random, so that sessions of other test runs on this machine are not heard.
    return f"239.74.{random.randint(1, 254)}.{random.randint(1, 254)}", random.randint(40000, 60000)


def local_bus(group: str, port: int, **options) -> can.BusABC:
    return open_bus(Bus("udp_multicast", group, options={"port": port, **options}), "rig: bus")


def bus_socket(bus: can.BusABC) -> socket.socket:
    """A duplicate of the bus's socket (closing it leaves the bus's open)."""
    return socket.fromfd(bus.fileno(), socket.AF_INET, socket.SOCK_DGRAM)


def other_address() -> str | None:
    """An IPv4 address of this machine that is not a loopback one, or None."""
    probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        probe.connect(("192.0.2.1", 9))  # no datagram is sent: this only picks a route
        addr = probe.getsockname()[0]
    except OSError:
        return None
    finally:
        probe.close()
    return None if addr.startswith("127.") or addr == "0.0.0.0" else addr


def test_a_local_udp_multicast_bus_binds_the_group_on_loopback_only():
    group, port = group_and_port()
    bus = local_bus(group, port)
    s = bus_socket(bus)
    try:
        assert s.getsockname() == (group, port)  # python-can binds ("", port): every interface
        iface = s.getsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_IF, 4)
        assert socket.inet_ntoa(iface) == "127.0.0.1"
        assert s.getsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_TTL) == 0
        assert s.getsockopt(socket.IPPROTO_IP, IP_MULTICAST_ALL) == 0
        device = s.getsockopt(socket.SOL_SOCKET, SO_BINDTODEVICE, 16).rstrip(b"\0")
        assert device in (b"lo", b"")  # b"" only where binding to a device is not permitted
    finally:
        s.close()
        bus.shutdown()
    # A rig that means the network (hop_limit > 0) gets python-can's own socket.
    net = local_bus(group, port, hop_limit=1)
    s = bus_socket(net)
    try:
        assert s.getsockname() == ("0.0.0.0", port)
    finally:
        s.close()
        net.shutdown()


def test_two_local_buses_talk_and_hear_no_other_host():
    group, port = group_and_port()
    a = local_bus(group, port)
    b = local_bus(group, port)
    sockets: list[socket.socket] = []
    try:
        other = other_address()
        control = None
        if other is not None:
            # What another host's datagrams look like here: from an address of another
            # interface. A socket joined as python-can joins (on that interface) hears them.
            control = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            sockets.append(control)
            control.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            control.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEPORT, 1)
            control.bind(("", port))
            control.setsockopt(
                socket.IPPROTO_IP,
                socket.IP_ADD_MEMBERSHIP,
                socket.inet_aton(group) + socket.inet_aton(other),
            )
            intruder = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            sockets.append(intruder)
            intruder.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_TTL, 0)  # stays here
            intruder.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_LOOP, 1)
            intruder.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_IF, socket.inet_aton(other))
            fake = pack_message(
                can.Message(arbitration_id=0x244, data=b"\xa1" + bytes(7), is_extended_id=False)
            )
            intruder.sendto(fake, (group, port))  # a motor reply, injected
            intruder.sendto(fake, (other, port))  # and straight to the port
        a.send(can.Message(arbitration_id=0x141, data=b"\xa1" + bytes(7), is_extended_id=False))
        got = b.recv(timeout=2.0)
        assert got is not None and got.arbitration_id == 0x141 and got.data[0] == 0xA1
        b.send(can.Message(arbitration_id=0x241, data=b"\xa1" + bytes(7), is_extended_id=False))
        heard = []
        end = time.monotonic() + 0.3
        while time.monotonic() < end:
            msg = a.recv(timeout=0.05)
            if msg is not None:
                heard.append(msg.arbitration_id)
        # a hears its own frame (multicast loops back) and b's, nothing injected.
        assert 0x241 in heard and 0x244 not in heard
        extra = b.recv(timeout=0.2)
        while extra is not None:
            assert extra.arbitration_id != 0x244
            extra = b.recv(timeout=0.05)
        if control is not None:
            control.settimeout(1.0)
            senders = set()
            try:
                while True:
                    data, (addr, _) = control.recvfrom(4096)
                    senders.add(addr)
            except TimeoutError:
                pass
            # The injected datagrams were deliverable on this machine: only the bus refused them.
            assert other in senders
        else:
            pytest.skip("no non-loopback IPv4 address here: only the socket options are tested")
    finally:
        for s in sockets:
            s.close()
        a.shutdown()
        b.shutdown()


@pytest.mark.parametrize(
    "channel, problem",
    [
        ("ff15:7079:7468:6f6e:6465:6d6f:6d63:6173", "an IPv6 group cannot be kept on this machine"),
        ("ff02::1", "use an IPv4 group such as 239.74.163.2"),
        ("127.0.0.1", "expected an IPv4 multicast group"),
        ("localhost", "expected an IPv4 multicast group"),
    ],
)
def test_a_local_bus_on_a_group_it_cannot_keep_local_is_refused(channel, problem):
    with pytest.raises(RigError) as e:
        open_bus(Bus("udp_multicast", channel, options={"port": 47999}), "rig.toml: bus")
    msg = str(e.value)
    assert msg.startswith("rig.toml: bus: udp_multicast channel ") and problem in msg
    assert "\n" not in msg


def test_the_restricted_socket_keeps_python_cans_receive_time_stamps():
    group, port = group_and_port()
    a = local_bus(group, port)
    b = local_bus(group, port)
    try:
        before = time.time()
        a.send(can.Message(arbitration_id=0x142, data=bytes(8), is_extended_id=False))
        got = b.recv(timeout=2.0)
        assert got is not None and before - 1 <= got.timestamp <= time.time() + 1
        s = bus_socket(b)
        try:
            assert s.getsockname() == (group, port)
            assert struct.unpack("i", s.getsockopt(socket.SOL_SOCKET, 35, 4))[0] == 1
        finally:
            s.close()
    finally:
        a.shutdown()
        b.shutdown()
