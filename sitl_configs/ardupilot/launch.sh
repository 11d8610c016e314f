#!/usr/bin/env bash
# Launch N ArduPilot SITL instances for a parallax formation (copter or plane).
#
#   sitl_configs/ardupilot/launch.sh copter 6      # paper / altitude experiment 1
#   sitl_configs/ardupilot/launch.sh plane 9       # experiment 2
#   sitl_configs/ardupilot/launch.sh copter 19     # experiment 3
#
# Needs an ArduPilot checkout: ARDUPILOT_DIR (default ~/ardupilot) with Tools/autotest.
# Instance i (0-based) is UAV i+1: MAVLink system id i+1, started at the PX4/SITL home
# of the scenarios (47.397742, 8.545594, 488 m) shifted 10 m east per instance.
# Ports (ArduPilot's scheme, 10 per instance): SERIAL0 TCP 5760+10*i, SERIAL1 TCP 5762+10*i.
# No MAVProxy: connect to each vehicle directly, e.g. for UAV 3:
#   parallax upload --vehicle tcp:127.0.0.1:5780 --plan plan.json --id 3
# Everything listens on 127.0.0.1 only. Stop with Ctrl-C (kills the instances it started).
set -euo pipefail

vehicle="${1:?usage: launch.sh copter|plane N [speedup]}"
count="${2:?usage: launch.sh copter|plane N [speedup]}"
speedup="${3:-1}"
here="$(cd "$(dirname "$0")" && pwd)"
ardupilot="${ARDUPILOT_DIR:-$HOME/ardupilot}"
case "$vehicle" in
  copter) frame_vehicle=ArduCopter; frame=quad ;;
  plane) frame_vehicle=ArduPlane; frame=plane ;;
  *) echo "vehicle must be copter or plane" >&2; exit 2 ;;
esac
if (( count < 1 || count > 19 )); then echo "N must be 1..19 (vehicles/uav01..19.parm)" >&2; exit 2; fi
sim="$ardupilot/Tools/autotest/sim_vehicle.py"
[[ -x "$sim" || -f "$sim" ]] || { echo "no $sim (set ARDUPILOT_DIR)" >&2; exit 2; }

pids=()
cleanup() { for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done; }
trap cleanup EXIT INT TERM

for (( i = 0; i < count; i++ )); do
  id=$(( i + 1 ))
  lon=$(python3 -c "import math; print(8.545594 + ($i * 10.0) / (6378137 * math.cos(math.radians(47.397742))) * 180 / math.pi)")
  params="$here/$vehicle.parm,$(printf "%s/vehicles/uav%02d.parm" "$here" "$id")"
  workdir="${TMPDIR:-/tmp}/parallax-sitl/ardupilot-$vehicle-$id"
  mkdir -p "$workdir"
  ( cd "$workdir" && python3 "$sim" -v "$frame_vehicle" -f "$frame" -I "$i" --sysid "$id" \
      --no-mavproxy --speedup "$speedup" -w \
      --custom-location="47.397742,$lon,488,0" --add-param-file="$params" \
      > "$workdir/sim.log" 2>&1 ) &
  pids+=("$!")
  echo "UAV $id: sysid $id, instance $i, tcp:127.0.0.1:$(( 5760 + 10 * i )) (log $workdir/sim.log)"
done
wait
