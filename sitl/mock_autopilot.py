#!/usr/bin/env python3
"""A mock PX4 or ArduPilot autopilot for riskplan's tests, built on pymavlink.

It speaks MAVLink over UDP (bound to a free port on 127.0.0.1, replying to
the last sender) or over a pseudo-terminal (a real serial line for the
client). It sends heartbeats, position and home telemetry, and serves the
mission protocol for mission, fence and rally lists the way its flavour
does: PX4 re-requests every 250 ms and gives up after 5 s; ArduPilot
re-requests every second, gives up after 8 s, asks with the legacy
MISSION_REQUEST and keeps the home position as mission item 0.

It reads lists back the way the real SITLs do (measured against
ArduCopter and PX4 SIH; the same table as riskplan's `link::readback`,
kept honest by the differential test in `tests/real_sitl.rs`): frames
in their INT or non-INT twin, fence items without autocontinue,
ArduPilot's filled-in LAND param4 and its home at mission seq 0. It
holds as much fence as they do (PX4 64 items; ArduPilot 554 bytes, 2 per
polygon plus 8 per vertex, NO_SPACE at the count beyond 69 items and
MAV_MISSION_ERROR at the end when the polygons do not fit). Like ArduPilot
on a SITL link, the ArduPilot flavour streams no GLOBAL_POSITION_INT or
HOME_POSITION until asked with MAV_CMD_SET_MESSAGE_INTERVAL; PX4 streams
them unasked.

What it stores is written as JSON to --store after every change, for the
tests to compare with what they sent. Faults can be injected: packet loss
in each direction, duplicates, reordering, delay, a NACK code at item k,
legacy requests only, MAVLink 1 only, forgetting everything mid-upload
(a reboot), not answering the mission protocol, and requiring signing.

On start it prints one line, `READY udp:<port>` or `READY pty:<path>`.
"""

import argparse
import json
import os
import pty
import random
import select
import socket
import sys
import time
import tty

PX4, ARDUPILOT = "px4", "ardupilot"

# What each autopilot changes in what it stores, per list (0 mission, 1 fence, 2 rally):
# frames sent -> frames read back, lists without autocontinue, parameters filled in.
FRAMES = {
    ARDUPILOT: {0: {6: 3, 5: 0, 2: 0}, 1: {3: 0, 5: 0, 6: 0}, 2: {6: 3, 5: 0}},
    PX4: {0: {3: 6, 0: 5}, 1: {0: 5, 3: 5, 6: 5}, 2: {3: 6, 0: 5}},
}
NO_AUTOCONTINUE = {ARDUPILOT: (1, 2), PX4: (1,)}
PARAM_FILLED = {ARDUPILOT: {(21, "param4"): (0.0, 1.0), (19, "param3"): (0.0, 1.0)}, PX4: {}}
PARAM_NOT_STORED = {ARDUPILOT: [(16, "param2")], PX4: []}  # read back as 0


# Mission commands PX4's SITL answers with MAV_MISSION_UNSUPPORTED (measured: ../shared/FACTS.md).
PX4_UNSUPPORTED = (18, 82)  # NAV_LOITER_TURNS, NAV_SPLINE_WAYPOINT


def stored_form(flavour, item):
    """The item as the autopilot keeps it and reports it on download."""
    it = dict(item)
    mtype = it["mission_type"]
    it["frame"] = FRAMES[flavour][mtype].get(it["frame"], it["frame"])
    if mtype in NO_AUTOCONTINUE[flavour]:
        it["autocontinue"] = 0
    if flavour == ARDUPILOT:  # NaN ("unset") parameters are stored as 0
        for param in ("param1", "param2", "param3", "param4"):
            if it[param] != it[param]:
                it[param] = 0.0
    for command, param in PARAM_NOT_STORED[flavour]:
        if it["command"] == command:
            it[param] = 0.0
    for (command, param), (sent, back) in PARAM_FILLED[flavour].items():
        if it["command"] == command and it[param] == sent:
            it[param] = back
    return it


def fence_fits(flavour, items):
    """Whether the fence polygons fit the autopilot's storage."""
    if flavour == PX4:
        return len(items) <= 64
    used, k = 0, 0
    while k < len(items):
        n = max(1, int(items[k]["param1"])) if items[k]["command"] in (5001, 5002) else 1
        used += 2 + 8 * n if items[k]["command"] in (5001, 5002) else 14
        k += n
    return used <= 554


def parse_args():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--flavour", choices=[PX4, ARDUPILOT], default=PX4)
    p.add_argument("--pty", action="store_true", help="serve on a pseudo-terminal instead of UDP")
    p.add_argument("--port", type=int, default=0, help="UDP port (0: a free one)")
    p.add_argument("--sysid", type=int, default=1)
    p.add_argument("--store", help="write the stored lists here as JSON")
    p.add_argument("--home", default="32.7129047,-117.1605667,20",
                   help="home lat,lon,alt, where the vehicle stands (default: the centre of the demo map's start cell 2,15)")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--drop-in", type=float, default=0.0, help="probability of dropping each received message")
    p.add_argument("--drop-out", type=float, default=0.0, help="probability of dropping each sent message")
    p.add_argument("--dup", type=float, default=0.0, help="probability of sending a message twice")
    p.add_argument("--reorder", type=float, default=0.0, help="probability of holding a message back behind the next")
    p.add_argument("--delay-ms", type=float, default=0.0, help="delay every sent message")
    p.add_argument("--burst", metavar="GOOD_S:BAD_S",
                   help="a two-state Gilbert-Elliott channel in time: good periods (mean GOOD_S s) and outages "
                        "(mean BAD_S s, every message lost both ways), exponentially distributed; on top of the other faults")
    p.add_argument("--lose-final-ack", action="store_true",
                   help="never send an upload's final ACK (the list is stored), nor again for a repeated last item, "
                        "as MAVSDK's MissionRawServer on a lossy link")
    p.add_argument("--nack", type=int, help="MAV_MISSION_RESULT to answer with")
    p.add_argument("--nack-at", type=int, default=-1, help="item at which to NACK (-1: on MISSION_COUNT)")
    p.add_argument("--legacy-request", action="store_true", help="ask with MISSION_REQUEST, never MISSION_REQUEST_INT")
    p.add_argument("--mavlink1", action="store_true", help="speak MAVLink 1 only")
    p.add_argument("--reboot-at", type=int, help="forget everything when item k arrives during an upload")
    p.add_argument("--silent", action="store_true", help="heartbeat, but never answer the mission protocol")
    p.add_argument("--stray-reads", type=int, default=0,
                   help="answer the first N downloads' item 1 with another list's (x 5000 off)")
    p.add_argument("--signing-key", help="file with a 32-byte key: sign, and ignore unsigned messages")
    p.add_argument("--rerequest-ms", type=float, help="re-request interval (default: 250 PX4, 1000 ArduPilot)")
    p.add_argument("--reposition-sysid", type=int, help="send --reposition as this system (a ground station) instead of the autopilot's")
    p.add_argument("--reposition", help="lat,lon: send COMMAND_INT MAV_CMD_DO_REPOSITION to system 245 component 191 once, 1 s after first contact")
    p.add_argument("--reposition-then", metavar="LAT,LON",
                   help="after the --reposition copies, send a different DO_REPOSITION to LAT,LON 0.3 s later")
    p.add_argument("--reposition-copies", type=int, default=1,
                   help="send the --reposition command this many times, 0.2 s apart (a ground station retransmitting)")
    return p.parse_args()


args = parse_args()
if not args.mavlink1:
    os.environ["MAVLINK20"] = "1"
if args.mavlink1:
    from pymavlink.dialects.v10 import ardupilotmega as mavlink
else:
    from pymavlink.dialects.v20 import ardupilotmega as mavlink

rng = random.Random(args.seed)
HOME = [float(v) for v in args.home.split(",")]


class Transport:
    """UDP socket or pty master, with fault injection on the way out."""

    def __init__(self):
        self.peer = None
        self.held = None
        self.delayed = []  # (due, bytes)
        if args.pty:
            self.master, slave = pty.openpty()
            tty.setraw(slave)
            tty.setraw(self.master)
            self.name = "pty:" + os.ttyname(slave)
            self._slave = slave  # keep it open so the line stays up
            self.fd = self.master
        else:
            self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            self.sock.bind(("127.0.0.1", args.port))
            self.name = "udp:%d" % self.sock.getsockname()[1]
            self.fd = self.sock.fileno()

    def read(self):
        if args.pty:
            try:
                return os.read(self.master, 4096)
            except OSError:
                return b""
        data, addr = self.sock.recvfrom(65536)
        self.peer = addr
        return data

    def _raw_send(self, data):
        if args.pty:
            os.write(self.master, data)
        elif self.peer is not None:
            self.sock.sendto(data, self.peer)

    def send(self, data):
        if rng.random() < args.drop_out or CHANNEL.down():
            return
        copies = 2 if rng.random() < args.dup else 1
        for _ in range(copies):
            if self.held is None and rng.random() < args.reorder:
                self.held = data
                continue
            self._queue(data)
            if self.held is not None:
                held, self.held = self.held, None
                self._queue(held)

    def _queue(self, data):
        if args.delay_ms > 0:
            self.delayed.append((time.monotonic() + args.delay_ms / 1000.0, data))
        else:
            self._raw_send(data)

    def flush_due(self):
        now = time.monotonic()
        due = [d for d in self.delayed if d[0] <= now]
        self.delayed = [d for d in self.delayed if d[0] > now]
        for _, data in due:
            self._raw_send(data)


class Autopilot:
    def __init__(self):
        self.t = Transport()
        self.mav = mavlink.MAVLink(None, srcSystem=args.sysid, srcComponent=1)
        self.mav.robust_parsing = True
        if args.signing_key:
            key = open(args.signing_key, "rb").read()
            if len(key) != 32:  # 64 hex digits, as riskplan also accepts
                key = bytes.fromhex(key.decode().strip())
            assert len(key) == 32, "the signing key must be 32 bytes or 64 hex digits"
            self.mav.signing.secret_key = key
            self.mav.signing.link_id = 0
            self.mav.signing.timestamp = int((time.time() - 1420070400) * 100 * 1000)
            self.mav.signing.sign_outgoing = True
            self.mav.signing.allow_unsigned_callback = lambda _mav, _msgid: False
        self.lists = {0: [], 1: [], 2: []}
        self.current = 0
        self.upload = None  # dict(type, count, items, expect, last_request, last_progress)
        self.uploads_done = 0
        self.cancelled = 0
        self.command_acks = []
        self.first_contact = None
        self.rerequest = 0.25 if args.flavour == PX4 else 1.0
        if args.rerequest_ms:
            self.rerequest = args.rerequest_ms / 1000.0
        self.finished = None  # (type, count, src) of the last completed upload
        self.give_up = 5.0 if args.flavour == PX4 else 8.0
        self.last_beat = 0.0
        self.signed_rejected = 0
        # Stream intervals in seconds by message id (0: off), as MAV_CMD_SET_MESSAGE_INTERVAL sets them.
        self.intervals = {33: 1.0, 242: 1.0} if args.flavour == PX4 else {}
        self.strays_left = args.stray_reads
        self.last_sent = {}
        self.interval_requests = []
        self.save()

    # -- output --------------------------------------------------------
    def send(self, msg):
        self.t.send(msg.pack(self.mav))

    def heartbeat(self):
        ap = mavlink.MAV_AUTOPILOT_PX4 if args.flavour == PX4 else mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
        self.send(self.mav.heartbeat_encode(mavlink.MAV_TYPE_QUADROTOR, ap, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 0, mavlink.MAV_STATE_STANDBY))
        self.last_beat = time.monotonic()

    def telemetry(self, now):
        """GLOBAL_POSITION_INT and HOME_POSITION at their stream intervals (ArduPilot: none until asked)."""
        lat, lon, alt = int(HOME[0] * 1e7), int(HOME[1] * 1e7), int(HOME[2] * 1000)
        boot_ms = int(time.monotonic() * 1000) & 0xFFFFFFFF
        for msg_id, interval in self.intervals.items():
            if interval <= 0 or now - self.last_sent.get(msg_id, 0.0) < interval:
                continue
            self.last_sent[msg_id] = now
            if msg_id == 33:
                self.send(self.mav.global_position_int_encode(boot_ms, lat, lon, alt, 0, 0, 0, 0, 0))
            elif msg_id == 242:
                self.send(self.mav.home_position_encode(lat, lon, alt, 0, 0, 0, [1, 0, 0, 0], 0, 0, 0))
            elif msg_id == 42 and not args.mavlink1:
                self.send(self.mav.mission_current_encode(self.current, len(self.lists[0]), 0, 0))

    def ack(self, target, mission_type, result):
        if args.mavlink1:
            self.send(self.mav.mission_ack_encode(target[0], target[1], result))
        else:
            self.send(self.mav.mission_ack_encode(target[0], target[1], result, mission_type))

    def request(self, target, mission_type, seq):
        legacy = args.legacy_request or args.flavour == ARDUPILOT
        if args.mavlink1:
            fn = self.mav.mission_request_encode if legacy else self.mav.mission_request_int_encode
            self.send(fn(target[0], target[1], seq))
        else:
            fn = self.mav.mission_request_encode if legacy else self.mav.mission_request_int_encode
            self.send(fn(target[0], target[1], seq, mission_type))

    def save(self):
        if not args.store:
            return
        names = {0: "mission", 1: "fence", 2: "rally"}
        doc = {names[k]: v for k, v in self.lists.items()}
        doc["current"] = self.current
        doc["uploads"] = self.uploads_done
        doc["cancelled"] = self.cancelled
        doc["command_acks"] = self.command_acks
        doc["interval_requests"] = self.interval_requests
        tmp = args.store + ".tmp"
        with open(tmp, "w") as f:
            json.dump(doc, f)
        os.replace(tmp, args.store)

    # -- mission protocol ---------------------------------------------
    def handle(self, m):
        kind = m.get_type()
        src = (m.get_srcSystem(), m.get_srcComponent())
        if kind == "COMMAND_ACK" and args.reposition_sysid is not None and m.target_system == args.reposition_sysid:
            # The answer to the ground station the mock speaks for.
            self.command_acks.append(dict(command=m.command, result=m.result))
            self.save()
            return
        target_ok = getattr(m, "target_system", args.sysid) in (0, args.sysid)
        if not target_ok or args.silent:
            return
        mtype = getattr(m, "mission_type", 0)
        if kind == "MISSION_COUNT":
            if args.nack is not None and args.nack_at < 0:
                self.ack(src, mtype, args.nack)
                return
            if mtype == 1 and m.count > (64 if args.flavour == PX4 else 69):
                self.ack(src, mtype, mavlink.MAV_MISSION_NO_SPACE)
                return
            if m.count == 0:
                self.lists[mtype] = []
                self.uploads_done += 1
                self.save()
                self.ack(src, mtype, mavlink.MAV_MISSION_ACCEPTED)
                return
            now = time.monotonic()
            self.finished = None
            self.upload = dict(type=mtype, count=m.count, items=[None] * m.count, expect=0, src=src, last_request=now, last_progress=now)
            self.request(src, mtype, 0)
        elif kind in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            up = self.upload
            if up is None and self.finished is not None:
                ftype, fcount, fsrc = self.finished
                if ftype == mtype and m.seq == fcount - 1 and not args.lose_final_ack:
                    # Our ACK was lost and the client sent the last item again: acknowledge again.
                    self.ack(fsrc, mtype, mavlink.MAV_MISSION_ACCEPTED)
                return
            if up is None or up["type"] != mtype:
                return
            if args.reboot_at is not None and m.seq == args.reboot_at:
                self.reboot()
                return
            if m.seq != up["expect"]:
                if args.flavour == ARDUPILOT:
                    # As ArduPilot's MissionItemProtocol: INVALID_SEQUENCE, the transfer goes on, and it
                    # asks again on its own timer.
                    self.ack(src, mtype, mavlink.MAV_MISSION_INVALID_SEQUENCE)
                else:
                    self.request(src, mtype, up["expect"])
                return
            if args.nack is not None and m.seq == args.nack_at:
                self.upload = None
                self.ack(src, mtype, args.nack)
                return
            if args.flavour == PX4 and mtype == 0 and m.command in PX4_UNSUPPORTED:
                # PX4 refuses these at upload ("Invalid item"), as its SITL does.
                self.upload = None
                self.ack(src, mtype, mavlink.MAV_MISSION_UNSUPPORTED)
                return
            up["items"][m.seq] = dict(seq=m.seq, frame=m.frame, command=m.command, current=m.current, autocontinue=m.autocontinue,
                                      param1=m.param1, param2=m.param2, param3=m.param3, param4=m.param4,
                                      x=m.x, y=m.y, z=m.z, mission_type=mtype)
            up["expect"] += 1
            up["last_progress"] = up["last_request"] = time.monotonic()
            if up["expect"] == up["count"]:
                if mtype == 1 and not fence_fits(args.flavour, up["items"]):
                    self.upload = None
                    self.ack(src, mtype, mavlink.MAV_MISSION_ERROR)
                    return
                self.lists[mtype] = [stored_form(args.flavour, it) for it in up["items"]]
                self.finished = (mtype, up["count"], src)
                self.upload = None
                self.uploads_done += 1
                self.save()
                if not args.lose_final_ack:
                    self.ack(src, mtype, mavlink.MAV_MISSION_ACCEPTED)
            else:
                self.request(src, mtype, up["expect"])
        elif kind == "MISSION_REQUEST_LIST":
            items = self.lists[mtype]
            if args.mavlink1:
                self.send(self.mav.mission_count_encode(src[0], src[1], len(items)))
            else:
                self.send(self.mav.mission_count_encode(src[0], src[1], len(items), mtype))
        elif kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            items = self.lists[mtype]
            if m.seq >= len(items):
                self.ack(src, mtype, mavlink.MAV_MISSION_INVALID_SEQUENCE)
                return
            it = dict(items[m.seq])
            if self.strays_left > 0 and m.seq == 1:
                # A stray item 1 (a radio's late copy of another list's): x 5000 off.
                self.strays_left -= 1
                it["x"] += 5000
            if args.flavour == ARDUPILOT and mtype == 0 and m.seq == 0:
                # ArduPilot reports its real home as item 0, in frame GLOBAL.
                it.update(x=int(HOME[0] * 1e7), y=int(HOME[1] * 1e7), z=HOME[2], frame=0)
            args_ = [src[0], src[1], it["seq"], it["frame"], it["command"], int(m.seq == self.current), it["autocontinue"],
                     it["param1"], it["param2"], it["param3"], it["param4"], it["x"], it["y"], it["z"]]
            if not args.mavlink1:
                args_.append(mtype)
            self.send(self.mav.mission_item_int_encode(*args_))
        elif kind == "COMMAND_LONG" and m.command == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL:
            msg_id, us = int(m.param1), m.param2
            self.intervals[msg_id] = 0 if us < 0 else (us / 1e6 if us > 0 else 1.0)
            self.interval_requests.append(dict(message=msg_id, interval_us=us))
            self.save()
            self.send(self.mav.command_ack_encode(m.command, mavlink.MAV_RESULT_ACCEPTED) if args.mavlink1 else
                      self.mav.command_ack_encode(m.command, mavlink.MAV_RESULT_ACCEPTED, 0, 0, src[0], src[1]))
        elif kind == "COMMAND_ACK":
            self.command_acks.append(dict(command=m.command, result=m.result))
            self.save()
        elif kind == "MISSION_ACK":
            if self.upload is not None and m.type == mavlink.MAV_MISSION_OPERATION_CANCELLED:
                self.upload = None
                self.cancelled += 1
                self.save()
        elif kind == "MISSION_CLEAR_ALL":
            self.lists[mtype] = []
            self.save()
            self.ack(src, mtype, mavlink.MAV_MISSION_ACCEPTED)
        elif kind == "MISSION_SET_CURRENT":
            if m.seq < len(self.lists[0]):
                self.current = m.seq
                self.save()
            if args.mavlink1:
                self.send(self.mav.mission_current_encode(self.current))
            else:
                self.send(self.mav.mission_current_encode(self.current, len(self.lists[0]), 0, 0))

    def reboot(self):
        """Forget everything, as a real autopilot does when it restarts mid-upload."""
        self.lists = {0: [], 1: [], 2: []}
        self.upload = None
        self.finished = None
        self.current = 0
        if args.flavour == ARDUPILOT:
            self.intervals = {}  # stream rates start at 0 again
        self.save()
        args.reboot_at = None  # reboot once

    def tick(self):
        now = time.monotonic()
        if args.reposition and self.first_contact is not None and now - self.first_contact > 1.0:
            lat, lon = (float(v) for v in args.reposition.split(","))
            sender = self.mav
            if args.reposition_sysid is not None:
                sender = mavlink.MAVLink(None, srcSystem=args.reposition_sysid, srcComponent=190)
            msg = sender.command_int_encode(245, 191, mavlink.MAV_FRAME_GLOBAL, mavlink.MAV_CMD_DO_REPOSITION, 0, 0,
                                            -1, 0, 0, float("nan"), int(lat * 1e7), int(lon * 1e7), 30.0)
            self.t.send(msg.pack(sender))
            args.reposition_copies -= 1
            if args.reposition_copies <= 0:
                args.reposition, args.reposition_then = args.reposition_then, None
                args.reposition_copies = 1
                self.first_contact = now - 0.7  # the next command, if any, in 0.3 s
            else:
                self.first_contact = now - 0.8  # the next copy in 0.2 s
        if self.t.peer is not None or args.pty:
            if now - self.last_beat >= 1.0:
                self.heartbeat()
            self.telemetry(now)
        up = self.upload
        if up is not None:
            if now - up["last_progress"] > self.give_up:
                self.upload = None
            elif now - up["last_request"] >= self.rerequest:
                up["last_request"] = now
                self.request(up["src"], up["type"], up["expect"])
        self.t.flush_due()

    def run(self):
        print("READY " + self.t.name, flush=True)
        while True:
            r, _, _ = select.select([self.t.fd], [], [], 0.02)
            if r:
                first = self.t.peer is None
                data = self.t.read()
                if not data:
                    continue
                if self.first_contact is None:
                    self.first_contact = time.monotonic()
                if first and not args.pty:
                    self.heartbeat()
                try:
                    msgs = self.mav.parse_buffer(data) or []
                except mavlink.MAVError:
                    msgs = []
                for m in msgs:
                    if m.get_type() == "BAD_DATA":
                        continue
                    if rng.random() < args.drop_in or CHANNEL.down():
                        continue
                    self.handle(m)
            self.tick()


class Channel:
    """A Gilbert-Elliott channel over time: up for Exp(good) s, down for Exp(bad) s."""

    def __init__(self, spec):
        self.good, self.bad = (float(v) for v in spec.split(":")) if spec else (0.0, 0.0)
        self.is_down = False
        self.until = time.monotonic() + (rng.expovariate(1.0 / self.good) if spec else float("inf"))

    def down(self):
        if self.bad <= 0:
            return False
        now = time.monotonic()
        while now >= self.until:
            self.is_down = not self.is_down
            self.until += rng.expovariate(1.0 / (self.bad if self.is_down else self.good))
        return self.is_down


CHANNEL = Channel(args.burst)

if __name__ == "__main__":
    try:
        Autopilot().run()
    except KeyboardInterrupt:
        sys.exit(0)
