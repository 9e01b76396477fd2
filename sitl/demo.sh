#!/usr/bin/env bash
# The demo's upload half: start the mock PX4 autopilot on a free UDP port,
# upload the planned route and its fence, download it back as a .plan, stop.
set -euo pipefail
BIN=${BIN:-target/release/riskplan}
OUT=${OUT:-out}
MAP=${MAP:-maps/city/demo.json}
FROM=${FROM:-2,15}
TO=${TO:-11,7}
mkdir -p "$OUT"
coproc MOCK { exec .venv/bin/python sitl/mock_autopilot.py --flavour px4 --store "$OUT/autopilot.json"; }
trap 'kill "$MOCK_PID" 2>/dev/null || true' EXIT
read -r ready <&"${MOCK[0]}"
port=${ready#READY udp:}
echo "mock PX4 autopilot listening on udp port $port"
"$BIN" upload --link "udpout:127.0.0.1:$port" --map "$MAP" --from "$FROM" --to "$TO" --fence
"$BIN" download --link "udpout:127.0.0.1:$port" --out "$OUT/demo-downloaded.plan"
echo "what the autopilot stored: $OUT/autopilot.json"
