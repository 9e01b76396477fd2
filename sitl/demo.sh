#!/usr/bin/env bash
# The demo's live half: start the mock PX4 autopilot on a free UDP port and
# the daemon with the bundled configuration, drop a goal into the inbox,
# wait for the verified mission, draw it from the daemon's own recording,
# then stop everything.
set -euo pipefail
BIN=${BIN:-target/release/riskplan}
OUT=${OUT:-out}
mkdir -p "$OUT"
rm -rf "$OUT/inbox" "$OUT/logs"
coproc MOCK { exec .venv/bin/python sitl/mock_autopilot.py --flavour px4 --home 32.7129047,-117.1605667,20 --store "$OUT/autopilot.json"; }
DAEMON_PID=
cleanup() {
  [ -n "$DAEMON_PID" ] && kill -TERM "$DAEMON_PID" 2>/dev/null || true
  kill "$MOCK_PID" 2>/dev/null || true
}
trap cleanup EXIT
read -r ready <&"${MOCK[0]}"
port=${ready#READY udp:}
echo "mock PX4 autopilot on udp port $port (home at cell 2,15 of the demo map)"
# The configuration's ../ paths point at the checkout wherever $OUT is.
sed -e "s/PORT/$port/" -e "s|\"\.\./|\"$PWD/|" sitl/demo-daemon.toml > "$OUT/daemon.toml"
"$BIN" daemon --config "$OUT/daemon.toml" 2> "$OUT/daemon.log" &
DAEMON_PID=$!
mkdir -p "$OUT/inbox"
echo '{"id": "demo-1", "goal": {"cell": [11, 7]}}' > "$OUT/inbox/.demo-1.json"
mv "$OUT/inbox/.demo-1.json" "$OUT/inbox/demo-1.json"
echo "goal demo-1 dropped into $OUT/inbox (to cell 11,7, from the vehicle's position)"
for _ in $(seq 1 200); do
  [ -f "$OUT/inbox/done/demo-1.json" ] || [ -f "$OUT/inbox/failed/demo-1.json" ] && break
  sleep 0.05
done
if [ -f "$OUT/inbox/done/demo-1.json" ]; then
  python3 -c "import json,sys; d=json.load(open(sys.argv[1])); u=d['upload']; print(f\"done: {d['route']['length']} moves, flight safety {d['flight_safety']:.4f}, {len(d['items'])} mission items and {u['fence_items']} fence items uploaded, verified={u['verified']}, in {u['duration_ms']:.0f} ms\")" "$OUT/inbox/done/demo-1.json"
else
  echo "the goal did not complete:"; cat "$OUT/inbox/failed/demo-1.json" 2>/dev/null || tail -5 "$OUT/daemon.log"; exit 1
fi
kill -TERM "$DAEMON_PID"; wait "$DAEMON_PID" || true; DAEMON_PID=
tlog=$(ls "$OUT"/logs/*.tlog | head -1)
"$BIN" replay "$tlog" --map maps/city/demo.json --png "$OUT/demo-replay.png"
echo "daemon log: $OUT/daemon.log; recording: $tlog; picture of the flown mission: $OUT/demo-replay.png"
