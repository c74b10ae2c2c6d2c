"""MAVLink peers for the runtime's tests: a pymavlink ground station, MAVProxy driven
through a pipe, and what the tests read of mission files."""

from __future__ import annotations

import os
import queue
import re
import shutil
import socket
import threading
import time
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil

from usvgnc.runtime.mavlink_common import TYPE_MASK_VELOCITY_YAW_RATE

mav = mavutil.mavlink


def free_port(kind=socket.SOCK_DGRAM) -> int:
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Gcs:
    """A minimal ground station on pymavlink: system 255, component 190."""

    def __init__(self, url: str):
        self.conn = mavutil.mavlink_connection(url, source_system=255, source_component=190)
        self.mav = self.conn.mav

    def close(self):
        self.conn.close()

    def wait(self, mtype, timeout=5.0, cond=None):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            m = self.conn.recv_match(type=mtype, blocking=True,
                                     timeout=max(end - time.monotonic(), 0.01))
            if m is not None and (cond is None or cond(m)):
                return m
        raise AssertionError(f"no {mtype} within {timeout} s")

    def collect(self, seconds, types=None):
        """``[(wall_s, msg)]`` received for ``seconds``."""
        out = []
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            m = self.conn.recv_match(type=types, blocking=True, timeout=0.05)
            if m is not None:
                out.append((time.monotonic(), m))
        return out

    def command(self, cmd, *params):
        p = [*params, 0, 0, 0, 0, 0, 0, 0][:7]
        self.mav.command_long_send(1, 1, cmd, 0, *p)
        return self.wait("COMMAND_ACK", cond=lambda m: m.command == cmd).result

    def setpoint(self, vx, yaw_rate, frame=mav.MAV_FRAME_BODY_NED,
                 type_mask=TYPE_MASK_VELOCITY_YAW_RATE):
        self.mav.set_position_target_local_ned_send(0, 1, 1, frame, type_mask, 0, 0, 0,
                                                    vx, 0, 0, 0, 0, 0, 0, yaw_rate)

    def drain(self):
        while self.conn.recv_msg() is not None:
            pass

    def upload(self, items, use_int=True, skip_first_request_of=None):
        """Upload ``items`` (tuples of MISSION_ITEM_INT fields after target ids) as a
        ground station does; returns the MISSION_ACK type. ``skip_first_request_of``:
        leave the first request of that item unanswered (the vehicle must ask again)."""
        self.mav.mission_count_send(1, 1, len(items), 0)
        skipped = False
        end = time.monotonic() + 10
        while time.monotonic() < end:
            m = self.conn.recv_match(type=["MISSION_REQUEST_INT", "MISSION_REQUEST",
                                           "MISSION_ACK"], blocking=True, timeout=0.5)
            if m is None:
                continue
            if m.get_type() == "MISSION_ACK":
                return m.type
            if m.seq == skip_first_request_of and not skipped:
                skipped = True
                continue
            seq, frame, cmd, cur, auto, p1, p2, p3, p4, x, y, z = items[m.seq]
            if use_int:
                self.mav.mission_item_int_send(1, 1, seq, frame, cmd, cur, auto, p1, p2, p3,
                                               p4, x, y, z, 0)
            else:
                self.mav.mission_item_send(1, 1, seq, frame, cmd, cur, auto, p1, p2, p3, p4,
                                           x / 1e7, y / 1e7, z, 0)
        raise AssertionError("upload did not finish")

    def download(self, use_int=True):
        self.drain()
        self.mav.mission_request_list_send(1, 1, 0)
        count = self.wait("MISSION_COUNT").count
        items = []
        for seq in range(count):
            if use_int:
                self.mav.mission_request_int_send(1, 1, seq, 0)
                m = self.wait("MISSION_ITEM_INT", cond=lambda m, s=seq: m.seq == s)
            else:
                self.mav.mission_request_send(1, 1, seq, 0)
                m = self.wait("MISSION_ITEM", cond=lambda m, s=seq: m.seq == s)
            items.append(m)
        self.mav.mission_ack_send(1, 1, mav.MAV_MISSION_ACCEPTED, 0)
        return items


def mavproxy_exe():
    exe = shutil.which("mavproxy.py")
    assert exe is not None, ("MAVProxy is not installed (pip install MAVProxy): the SITL "
                             "is tested against it")
    return exe


class Lines:
    """The lines a subprocess prints, read by a thread."""

    def __init__(self, stream):
        self.lines: list[str] = []
        self._q: queue.Queue = queue.Queue()
        self._t = threading.Thread(target=self._read, args=(stream,), daemon=True)
        self._t.start()

    def _read(self, stream):
        for line in stream:
            self._q.put(line)

    def wait_for(self, pattern, timeout):
        rx = re.compile(pattern)
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            try:
                line = self._q.get(timeout=0.05)
            except queue.Empty:
                continue
            self.lines.append(line)
            if rx.search(line):
                return line
        raise AssertionError(f"{pattern!r} not printed in {timeout} s:\n{''.join(self.lines)}")

    def join(self):
        self._t.join(timeout=5)
        while not self._q.empty():
            self.lines.append(self._q.get())


def wpl_waypoints(file: Path):
    out = []
    for line in file.read_text().splitlines()[1:]:
        f = line.split()
        if f and int(f[0]) > 0 and int(f[3]) == mav.MAV_CMD_NAV_WAYPOINT:
            out.append((float(f[8]), float(f[9])))
    return out
