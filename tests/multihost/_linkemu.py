"""The emulated wire between two lab hosts: forwards Ethernet frames between two interfaces,
dropping and delaying them as ``tc netem delay D J loss L`` on each end would.

Run inside the lab's wire namespace (which holds nothing but the two interfaces) as
``python _linkemu.py IF_A IF_B``. It prints ``ready`` once both packet sockets are bound, then
takes one JSON command per line on stdin and answers one JSON line on stdout:

* ``{"loss": L, "delay": D, "jitter": J, "reorder": R, "seed": S}``: from now on each frame, in
  each direction, is dropped with probability L, else sent D + U(-J, J) seconds after it arrived.
  With R true the draws are independent, so frames overtake each other as with netem's default;
  with R false a frame never leaves before the one ahead of it (netem with a rate or a pfifo
  child: the delay varies, the order is kept). The answer is the new setting.
* ``{"stats": true}``: frames forwarded and dropped per direction, and how late this process sent
  them after they were due (``late_ms_max``, ``late_over_5ms``): its own lateness, which a real
  wire does not have.

The wire stands for hardware, which takes no CPU from the hosts; on a machine whose cores the
hosts' processes share with it, it asks for a nice of -10 (where it may), so that the link's
delay stays the one set rather than this process's wait for a core.

It stops at the end of stdin. Pure standard library (AF_PACKET raw sockets), so it needs no
kernel module beyond what veth and packet sockets need.
"""

from __future__ import annotations

import contextlib
import heapq
import json
import os
import random
import select
import socket
import struct
import sys
import time

ETH_P_ALL = 0x0003
PACKET_OUTGOING = 4
SOL_PACKET = 263
PACKET_IGNORE_OUTGOING = 23
# Linux's SO_TIMESTAMPNS (also the control message's type); Python's socket module lacks it.
SO_TIMESTAMPNS = 35
TIMESPEC = struct.Struct("@qq")


def bind(interface: str) -> socket.socket:
    sock = socket.socket(socket.AF_PACKET, socket.SOCK_RAW, socket.htons(ETH_P_ALL))
    sock.bind((interface, 0))
    # Frames this wire itself sends must not come back to it as input.
    with contextlib.suppress(OSError):  # older kernels: filtered by packet type below
        sock.setsockopt(SOL_PACKET, PACKET_IGNORE_OUTGOING, 1)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 4 << 20)
    # The kernel's receive time of each frame: a frame's delay runs from when it reached the wire,
    # not from when this process, waiting for a core, got round to reading it.
    with contextlib.suppress(OSError):
        sock.setsockopt(socket.SOL_SOCKET, SO_TIMESTAMPNS, 1)
    sock.setblocking(False)
    return sock


def without_udp_checksum(frame: bytes) -> bytes:
    """The frame with an IPv4 UDP datagram's checksum set to 0 ("none", allowed over IPv4).

    The sending host's veth leaves the UDP checksum to the hardware (checksum offload), so the
    frame as captured here carries only a partial sum; sent on as it is, the far host would drop
    it as corrupt.
    """
    if len(frame) < 42 or frame[12:14] != b"\x08\x00" or frame[23] != 17:
        return frame
    if (frame[20] & 0x1F) or frame[21]:  # not the first fragment: no UDP header here
        return frame
    udp = 14 + (frame[14] & 0x0F) * 4
    out = bytearray(frame)
    out[udp + 6 : udp + 8] = b"\x00\x00"
    return bytes(out)


def main(argv: list[str]) -> int:
    if len(argv) != 2:
        print("usage: _linkemu.py IF_A IF_B", file=sys.stderr)
        return 2
    sockets = [bind(argv[0]), bind(argv[1])]
    other = {sockets[0].fileno(): sockets[1], sockets[1].fileno(): sockets[0]}
    direction = {sockets[0].fileno(): "a_to_b", sockets[1].fileno(): "b_to_a"}
    with contextlib.suppress(OSError):  # not root: the default priority
        os.nice(-10)
    stats: dict[str, dict[str, float]] = {
        d: {"forwarded": 0, "dropped": 0, "send_errors": 0, "late_ms_max": 0.0, "late_over_5ms": 0}
        for d in direction.values()
    }
    loss, delay, jitter, reorder = 0.0, 0.0, 0.0, True
    last_due = {way: 0.0 for way in direction.values()}
    rng = random.Random(1)
    pending: list[tuple[float, int, socket.socket, bytes, str]] = []
    order = 0
    stdin = sys.stdin.fileno()
    realtime_to_monotonic = time.monotonic() - time.time()
    print("ready", flush=True)
    while True:
        now = time.monotonic()
        timeout = max(0.0, pending[0][0] - now) if pending else 1.0
        readable, _, _ = select.select([*sockets, stdin], [], [], timeout)
        for ready in readable:
            if ready == stdin:
                line = sys.stdin.readline()
                if not line:
                    return 0
                command = json.loads(line)
                if command.get("stats"):
                    print(json.dumps(stats), flush=True)
                    continue
                loss, delay = float(command["loss"]), float(command["delay"])
                jitter, reorder = float(command["jitter"]), bool(command.get("reorder", True))
                rng.seed(int(command.get("seed", 1)))
                print(json.dumps({"loss": loss, "delay": delay, "jitter": jitter, "reorder": reorder}),
                      flush=True)
                continue
            key = ready.fileno()
            out, way = other[key], direction[key]
            read_at = time.monotonic()
            while True:
                try:
                    frame, ancillary, _, address = ready.recvmsg(1 << 18, 64)
                except BlockingIOError:
                    break
                arrived = read_at
                for level, kind, value in ancillary:
                    if level == socket.SOL_SOCKET and kind == SO_TIMESTAMPNS and len(value) >= TIMESPEC.size:
                        sec, nsec = TIMESPEC.unpack_from(value)
                        arrived = min(read_at, sec + nsec * 1e-9 + realtime_to_monotonic)
                if address[2] == PACKET_OUTGOING:
                    continue
                if loss and rng.random() < loss:
                    stats[way]["dropped"] += 1
                    continue
                due = arrived + max(0.0, delay + (rng.uniform(-jitter, jitter) if jitter else 0.0))
                if not reorder:
                    due = last_due[way] = max(due, last_due[way])
                order += 1
                heapq.heappush(pending, (due, order, out, without_udp_checksum(frame), way))
        now = time.monotonic()
        while pending and pending[0][0] <= now:
            due, _, out, frame, way = heapq.heappop(pending)
            late = (now - due) * 1e3
            if late > 5.0:
                stats[way]["late_over_5ms"] += 1
            stats[way]["late_ms_max"] = round(max(stats[way]["late_ms_max"], late), 1)
            try:
                out.send(frame)
                stats[way]["forwarded"] += 1
            except OSError:
                # The far end is down (a cut): the frame is lost, as on a real wire.
                stats[way]["send_errors"] += 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
