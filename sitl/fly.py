#!/usr/bin/env python3
"""Fly the mission an autopilot holds and record its track (pymavlink).

Used by the tests against the real SITLs (`tests/real_sitl.rs`): it takes
the autopilot's link after riskplan uploaded a mission, asks for
GLOBAL_POSITION_INT and FENCE_STATUS, enables the fence, arms, starts the
mission (ArduPilot: GUIDED, arm, MAV_CMD_MISSION_START; PX4: its six
~240 Hz streams off on this link, AUTO.MISSION, arm; each confirmed by
the ACK or the heartbeat, reading all the while) and records every
position until the vehicle has landed and disarmed; with --drop it
renames files once the vehicle has flown so far (a new goal, a changed
map, mid-flight). It writes JSON: {"track":
[[lat, lon, relative_alt_m], ...], "fence_breaches": N, "landed": bool,
"seconds": wall time, "dropped_at": [track index of each drop]}.

  fly.py --link tcp:127.0.0.1:5760 --flavour ardupilot --out track.json
"""

import argparse
import json
import lzma
import math
import os
import socket
import struct
import sys
import time

os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil  # noqa: E402

p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
p.add_argument("--link", required=True, help="pymavlink address, e.g. tcp:127.0.0.1:5760 or udpin:127.0.0.1:14540")
p.add_argument("--flavour", choices=["ardupilot", "px4"], required=True)
p.add_argument("--out", required=True)
p.add_argument("--timeout", type=float, default=240.0, help="wall seconds before giving up")
p.add_argument("--param", action="append", default=[], help="NAME=VALUE to set before the flight (ArduPilot)")
p.add_argument("--reposition", metavar="LAT,LON",
               help="first send COMMAND_INT MAV_CMD_DO_REPOSITION to riskplan's daemon (system 245, component 191) "
                    "through the autopilot and wait for its COMMAND_ACK ACCEPTED (the mission is then uploaded)")
p.add_argument("--drop", action="append", default=[], metavar="METRES:SRC:DST",
               help="once the vehicle has flown METRES in the air, rename file SRC to DST (a goal into a daemon's "
                    "inbox, a new risk map over the one it watches); in the order given")
args = p.parse_args()
drops = [d.split(":", 2) for d in args.drop]

m = mavutil.mavlink_connection(args.link, source_system=246, source_component=190)
# A ground station's heartbeat first: PX4's UDP links answer the peer they hear from.
m.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
# The autopilot's own heartbeat: a forwarding autopilot also passes on its companions' (riskplan's daemon).
deadline = time.time() + 20
while True:
    hb = m.recv_match(type="HEARTBEAT", blocking=True, timeout=1.0)
    if hb is not None and hb.autopilot != mavutil.mavlink.MAV_AUTOPILOT_INVALID:
        break
    if time.time() > deadline:
        print("fly.py: no autopilot heartbeat on " + args.link, file=sys.stderr)
        sys.exit(1)
    m.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
ts, tc = hb.get_srcSystem(), hb.get_srcComponent()
mav = m.mav


last_beat = [0.0]
results = {}  # the last COMMAND_ACK result of each command, for the failure message
said = []  # STATUSTEXT and PX4 events from the autopilot, for the failure message
health = {}  # the autopilot's last SYS_STATUS health and ESTIMATOR_STATUS flags, for the failure message
NOTED = ["STATUSTEXT", "UNKNOWN_410", "SYS_STATUS", "ESTIMATOR_STATUS", "HOME_POSITION", "HEARTBEAT"]  # note() keeps


def px4_events():
    """PX4's event metadata ({(component, sub id): (message, argument types)}), from its build's
    etc/extras/all_events.json.xz beside $PX4_SITL; {} where there is none."""
    sitl = os.environ.get("PX4_SITL") or os.path.join(os.path.dirname(os.path.abspath(__file__)),
                                                      "../../shared/sitl/px4/px4-sitl")
    path = os.path.join(os.path.dirname(sitl), "etc/extras/all_events.json.xz")
    try:
        meta = json.loads(lzma.open(path).read())
    except (OSError, ValueError):
        return {}
    table = {}
    for comp_id, comp in meta["components"].items():
        enums = {name: e["type"] for name, e in comp.get("enums", {}).items()}
        for group in comp["event_groups"].values():
            for sub_id, e in group["events"].items():
                types = [enums.get(a["type"], a["type"]) for a in e.get("arguments", [])]
                table[(int(comp_id), int(sub_id))] = (e["message"], types)
    return table


EVENTS = px4_events() if args.flavour == "px4" else {}
CTYPES = {"uint8_t": "B", "int8_t": "b", "uint16_t": "H", "int16_t": "h", "uint32_t": "I", "int32_t": "i",
          "uint64_t": "Q", "int64_t": "q", "float": "f"}


def event_text(msg):
    """An EVENT (id 410, which pymavlink's dialect lacks) as PX4's text: after MAVLink 2's 10-byte
    header, id uint32, time uint32, sequence uint16, destination component and system, log levels,
    then 40 bytes of arguments (trailing zeros cut)."""
    data = bytes(msg.data)  # pymavlink keeps the whole frame of a message it cannot decode
    data = (data[10:10 + data[1]] if data[:1] == b"\xfd" else data).ljust(53, b"\0")
    ident = struct.unpack_from("<I", data)[0]
    message, types = EVENTS.get((ident >> 24, ident & 0xFFFFFF), ("event %d" % ident, []))
    args_bytes, values, at = data[13:], [], 0
    for t in types:
        code = CTYPES.get(t, "B")
        values.append(struct.unpack_from("<" + code, args_bytes, at)[0])
        at += struct.calcsize(code)
    for i, v in enumerate(values):
        message = message.replace("{%d}" % (i + 1), str(v))
    return message


def note(msg):
    """Keep what the autopilot says, how healthy it is and its mode and arming state."""
    kind = msg.get_type()
    if kind == "STATUSTEXT":
        text = msg.text.strip()
        if msg.id and msg.chunk_seq and said:  # a long text's later chunk
            said[-1] += text
        else:
            said.append(text)
    elif kind == "UNKNOWN_410":
        said.append("event: " + event_text(msg))
    elif kind == "SYS_STATUS":
        health["prearm_ok"] = bool(msg.onboard_control_sensors_health & 0x10000000)
    elif kind == "ESTIMATOR_STATUS":
        health["ekf_flags"] = hex(msg.flags)
    elif kind == "HOME_POSITION":
        health["home"] = True
    elif kind == "HEARTBEAT" and (msg.get_srcSystem(), msg.get_srcComponent()) == (ts, tc):
        health["custom_mode"] = msg.custom_mode
        health["armed"] = bool(msg.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED)


def beat():
    if time.time() - last_beat[0] >= 1.0:
        last_beat[0] = time.time()
        m.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)


def pump(seconds):
    """Read (and note) for `seconds`: a reader that pauses on PX4's links loses what comes next."""
    end = time.time() + seconds
    while time.time() < end:
        beat()
        msg = m.recv_match(type=NOTED, blocking=True, timeout=max(0.01, min(0.2, end - time.time())))
        if msg is not None:
            note(msg)


def command(cmd, *params, wait=True, reached=None):
    """COMMAND_LONG to the autopilot until it is accepted, or `reached()` (the state it asks for,
    seen in the heartbeat: an ACK can be lost where a state cannot) holds; False on a final
    refusal (denied, unsupported, failed) or after ten unanswered tries."""
    params = list(params) + [0] * (7 - len(params))
    for _ in range(10):
        beat()
        mav.command_long_send(ts, tc, cmd, 0, *params)
        if not wait:
            return True
        deadline = time.time() + 1.0
        while time.time() < deadline:
            ack = m.recv_match(type=["COMMAND_ACK"] + NOTED, blocking=True, timeout=0.2)
            if ack is not None and ack.get_type() != "COMMAND_ACK":
                note(ack)
                if reached is not None and reached():
                    return True
                continue
            if ack is not None and ack.command == cmd:
                results[cmd] = ack.result
                if ack.result == mavutil.mavlink.MAV_RESULT_ACCEPTED:
                    return True
                if ack.result != mavutil.mavlink.MAV_RESULT_TEMPORARILY_REJECTED:
                    return False
                break
        pump(0.5)
    return False


def fail(msg):
    print("fly.py: %s (the last COMMAND_ACK result of each command: %s; the autopilot said: %s; its health: %s)"
          % (msg, results or "none", said[-8:], health), file=sys.stderr)
    sys.exit(1)


if args.reposition:
    lat, lon = (float(v) for v in args.reposition.split(","))
    mav.command_int_send(245, 191, 0, mavutil.mavlink.MAV_CMD_DO_REPOSITION, 0, 0, -1, 0, 0, float("nan"),
                         int(round(lat * 1e7)), int(round(lon * 1e7)), 30.0)
    deadline = time.time() + 60
    while True:
        beat()
        ack = m.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.5)
        if ack is not None and ack.get_srcSystem() == 245 and ack.command == mavutil.mavlink.MAV_CMD_DO_REPOSITION:
            results[ack.command] = ack.result
            if ack.result == mavutil.mavlink.MAV_RESULT_IN_PROGRESS:
                continue
            if ack.result != 0:
                fail("the daemon refused the reposition goal")
            print("fly.py: the daemon accepted the reposition goal", file=sys.stderr)
            break
        if time.time() > deadline:
            fail("no COMMAND_ACK from the daemon for the reposition goal")


for spec in args.param:
    name, value = spec.split("=")
    mav.param_set_send(ts, tc, name.encode(), float(value), mavutil.mavlink.MAV_PARAM_TYPE_REAL32)
    time.sleep(0.05)
try:  # PX4 streams about 2,000 messages a second on each link; the default 200 KB holds 0.1 s of them
    m.port.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
except (AttributeError, OSError):
    pass
if args.flavour == "px4":
    # Quiet PX4's link (ATTITUDE, ATTITUDE_QUATERNION, LOCAL_POSITION_NED, SERVO_OUTPUT_RAW,
    # ATTITUDE_TARGET, POSITION_TARGET_LOCAL_NED at about 240 Hz each): a pymavlink reader under
    # load fell behind them and the socket dropped the COMMAND_ACKs among them for a whole minute.
    for msg_id in (30, 31, 32, 36, 83, 85):
        command(mavutil.mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, -1, wait=False)
    pump(0.3)
for msg_id, us in ((33, 100000), (162, 200000)):  # GLOBAL_POSITION_INT 10 Hz, FENCE_STATUS 5 Hz (not PX4's)
    command(mavutil.mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, us)


def insist(what, cmd, *params, reached):
    """`command` again every half second until it is accepted or reached, or fail after a minute."""
    deadline = time.time() + 60
    while not command(cmd, *params, reached=reached):
        if time.time() > deadline:
            fail(what + " refused")
        pump(0.5)


t0 = time.time()
track, breaches, armed_seen, landed = [], 0, False, False
flown, dropped = 0.0, []  # metres flown in the air; the track index of each drop
armed = lambda: health.get("armed")  # noqa: E731
if args.flavour == "ardupilot":
    command(mavutil.mavlink.MAV_CMD_DO_FENCE_ENABLE, 1)
    insist("GUIDED", mavutil.mavlink.MAV_CMD_DO_SET_MODE, 1, 4,
           reached=lambda: health.get("custom_mode") == 4)
    insist("arming", mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1, reached=armed)
    insist("MISSION_START", mavutil.mavlink.MAV_CMD_MISSION_START, 0, 0,
           reached=lambda: health.get("custom_mode") == 3)  # AUTO
else:
    # AUTO (4), MISSION (4): PX4's custom main and sub mode, bytes 2 and 3 of custom_mode.
    insist("AUTO.MISSION", mavutil.mavlink.MAV_CMD_DO_SET_MODE, 1, 4, 4,
           reached=lambda: health.get("custom_mode") == (4 << 16 | 4 << 24))
    insist("arming", mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1, reached=armed)

while time.time() - t0 < args.timeout:
    beat()
    msg = m.recv_match(type=["GLOBAL_POSITION_INT", "FENCE_STATUS", "HEARTBEAT"], blocking=True, timeout=1.0)
    if msg is None:
        continue
    kind = msg.get_type()
    if kind == "GLOBAL_POSITION_INT":
        point = [msg.lat / 1e7, msg.lon / 1e7, msg.relative_alt / 1000.0]
        if track and point[2] > 2.0 and track[-1][2] > 2.0:
            dn = (point[0] - track[-1][0]) * 111320.0
            de = (point[1] - track[-1][1]) * 111320.0 * math.cos(math.radians(point[0]))
            flown += math.hypot(dn, de)
        track.append(point)
        while drops and flown >= float(drops[0][0]):
            metres, src, dst = drops.pop(0)
            os.replace(src, dst)
            print("fly.py: %.0f m flown: %s -> %s" % (flown, src, dst), file=sys.stderr)
            dropped.append(len(track) - 1)
    elif kind == "FENCE_STATUS":
        breaches = max(breaches, msg.breach_count)
    elif kind == "HEARTBEAT" and msg.get_srcSystem() == ts and msg.autopilot != mavutil.mavlink.MAV_AUTOPILOT_INVALID:
        if os.environ.get("FLY_DEBUG"):
            print("mode", msg.custom_mode, "armed", msg.base_mode & 128, "points", len(track), track[-1:] , file=sys.stderr)
        armed = bool(msg.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
        if armed:
            armed_seen = True
        elif armed_seen and track and max(t[2] for t in track) > 2.0:
            landed = True
            break

with open(args.out, "w") as f:
    json.dump({"track": track, "fence_breaches": breaches, "landed": landed, "seconds": time.time() - t0,
               "dropped_at": dropped}, f)
