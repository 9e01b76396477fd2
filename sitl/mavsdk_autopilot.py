#!/usr/bin/env python3
"""An autopilot-side mission server we did not write: MAVSDK's MissionRawServer.

MAVSDK (pip `mavsdk`, the C++ library through its C bindings) runs as an
autopilot component on UDP, heartbeats, and serves the mission protocol.
Each list it receives (MAVSDK reports mission, fence and rally uploads to
the same subscriber) is written as JSON to --store, by mission type, so the tests can
compare it with what `riskplan upload` sent; downloads are served by
MAVSDK itself from what it stored.

Prints `READY udp:<port>` once listening.
"""

import argparse
import json
import os
import socket
import threading
import time

from mavsdk import ComponentType, Configuration, Mavsdk
from mavsdk.plugins.mission_raw_server import MissionRawServer


def free_port():
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--store", required=True)
    a = p.parse_args()
    cfg = Configuration.create_with_component_type(ComponentType.AUTOPILOT)
    m = Mavsdk(cfg)
    port = free_port()
    m.add_any_connection(f"udpin://127.0.0.1:{port}")
    server = MissionRawServer(m.server_component())
    lock = threading.Lock()
    state = {"mission": [], "fence": [], "rally": [], "uploads": 0}

    def on_mission(result, plan, _ud):
        with lock:
            items = [
                dict(seq=i.seq, frame=i.frame, command=i.command, current=i.current, autocontinue=i.autocontinue,
                     param1=i.param1, param2=i.param2, param3=i.param3, param4=i.param4, x=i.x, y=i.y, z=i.z,
                     mission_type=i.mission_type)
                for i in plan.mission_items
            ]
            kind = ["mission", "fence", "rally"][items[0]["mission_type"]] if items else "mission"
            state[kind] = items
            state["uploads"] += 1
            state["result"] = str(result)
            tmp = a.store + ".tmp"
            with open(tmp, "w") as f:
                json.dump(state, f)
            os.replace(tmp, a.store)

    server.subscribe_incoming_mission(on_mission)
    print(f"READY udp:{port}", flush=True)
    while True:
        time.sleep(1)


if __name__ == "__main__":
    main()
