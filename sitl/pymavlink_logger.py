#!/usr/bin/env python3
"""A minimal autopilot on pymavlink's own mavutil connection, logging with
pymavlink's own logger (`mavfile.setup_logfile`, the .tlog format), so the
replay tests read a tlog written by code we did not write.

It listens on TCP (pymavlink logs received messages on stream links; its
UDP links do not log), heartbeats as a PX4 autopilot, accepts mission
uploads (requests each item with MISSION_REQUEST_INT, then ACKs) and exits
after --uploads uploads. Prints `READY tcp:<port>`.
"""

import argparse
import os
import socket
import time

os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil  # noqa: E402


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--tlog", required=True)
    p.add_argument("--store", help="unused; accepted for the test harness")
    p.add_argument("--uploads", type=int, default=1)
    a = p.parse_args()
    s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    m = mavutil.mavlink_connection(f"tcpin:127.0.0.1:{port}", source_system=1, source_component=1)
    m.setup_logfile(a.tlog)
    print(f"READY tcp:{port}", flush=True)
    done, upload, last_beat, heard = 0, None, 0.0, False
    while done < a.uploads:
        now = time.time()
        if heard and now - last_beat > 0.5:
            m.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_QUADROTOR, mavutil.mavlink.MAV_AUTOPILOT_PX4, 0, 0, 0)
            last_beat = now
        msg = m.recv_match(blocking=True, timeout=0.1)
        if msg is None:
            continue
        heard = True  # the client is connected
        t = msg.get_type()
        if t == "MISSION_COUNT" and msg.count > 0:
            upload = dict(count=msg.count, next=0, src=(msg.get_srcSystem(), msg.get_srcComponent()), type=msg.mission_type)
            m.mav.mission_request_int_send(upload["src"][0], upload["src"][1], 0, upload["type"])
        elif t == "MISSION_ITEM_INT" and upload is not None and msg.seq == upload["next"]:
            upload["next"] += 1
            if upload["next"] == upload["count"]:
                m.mav.mission_ack_send(upload["src"][0], upload["src"][1], 0, upload["type"])
                upload = None
                done += 1
            else:
                m.mav.mission_request_int_send(upload["src"][0], upload["src"][1], upload["next"], upload["type"])
    m.logfile.close()
    m.close()


if __name__ == "__main__":
    main()
