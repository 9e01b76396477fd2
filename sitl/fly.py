#!/usr/bin/env python3
"""Fly the mission an autopilot holds and record its track (pymavlink).

Used by the tests against the real SITLs (`tests/real_sitl.rs`): it takes
the autopilot's link after riskplan uploaded a mission, asks for
GLOBAL_POSITION_INT and FENCE_STATUS, enables the fence, arms, starts the
mission (ArduPilot: GUIDED, arm, MAV_CMD_MISSION_START; PX4: AUTO.MISSION,
arm) and records every position until the vehicle has landed and
disarmed; with --drop it renames files once the vehicle has flown so
far (a new goal, a changed map, mid-flight). It writes JSON: {"track":
[[lat, lon, relative_alt_m], ...], "fence_breaches": N, "landed": bool,
"seconds": wall time, "dropped_at": [track index of each drop]}.

  fly.py --link tcp:127.0.0.1:5760 --flavour ardupilot --out track.json
"""

import argparse
import json
import math
import os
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
last_result = [None]  # of the last COMMAND_ACK, for the failure message
said = []  # STATUSTEXT from the autopilot, for the failure message


def beat():
    if time.time() - last_beat[0] >= 1.0:
        last_beat[0] = time.time()
        m.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)


def command(cmd, *params, wait=True):
    params = list(params) + [0] * (7 - len(params))
    for _ in range(10):
        beat()
        mav.command_long_send(ts, tc, cmd, 0, *params)
        if not wait:
            return True
        deadline = time.time() + 1.0
        while time.time() < deadline:
            ack = m.recv_match(type=["COMMAND_ACK", "STATUSTEXT"], blocking=True, timeout=0.2)
            if ack is not None and ack.get_type() == "STATUSTEXT":
                said.append(ack.text)
                continue
            if ack is not None and ack.command == cmd:
                last_result[0] = ack.result
                if ack.result == 0:
                    return True
                break
        time.sleep(0.5)
    return False


def fail(msg):
    print("fly.py: %s (last COMMAND_ACK result: %s; the autopilot said: %s)" % (msg, last_result[0], said[-5:]),
          file=sys.stderr)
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
            last_result[0] = ack.result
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
for msg_id, us in ((33, 100000), (162, 200000)):  # GLOBAL_POSITION_INT 10 Hz, FENCE_STATUS 5 Hz
    command(mavutil.mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, us)

t0 = time.time()
track, breaches, armed_seen, landed = [], 0, False, False
flown, dropped = 0.0, []  # metres flown in the air; the track index of each drop
if args.flavour == "ardupilot":
    command(mavutil.mavlink.MAV_CMD_DO_FENCE_ENABLE, 1)
    if not command(mavutil.mavlink.MAV_CMD_DO_SET_MODE, 1, 4):  # GUIDED
        fail("GUIDED refused")
    deadline = time.time() + 60
    while not command(mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1):
        if time.time() > deadline:
            fail("arming refused")
    if not command(mavutil.mavlink.MAV_CMD_MISSION_START, 0, 0):
        fail("MISSION_START refused")
else:
    deadline = time.time() + 60
    # AUTO (4), MISSION (4): PX4's custom main and sub mode.
    while not command(mavutil.mavlink.MAV_CMD_DO_SET_MODE, 1, 4, 4):
        if time.time() > deadline:
            fail("AUTO.MISSION refused")
    while not command(mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1):
        if time.time() > deadline:
            fail("arming refused")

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
