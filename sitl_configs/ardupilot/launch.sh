#!/usr/bin/env bash
# Launch N ArduPilot SITL instances for a parallax formation (copter or plane), directly
# (no sim_vehicle.py, no MAVProxy), and watch them.
#
#   sitl_configs/ardupilot/launch.sh copter 6        # paper / altitude experiment 1
#   sitl_configs/ardupilot/launch.sh plane 9 5       # experiment 2, speed-up 5
#   sitl_configs/ardupilot/launch.sh copter 19       # experiment 3
#
# UAV k (1..N) runs as SITL instance i = FIRST + k - 1 in its own working folder, with
# system id k (--sysid), at its own home: the scenarios' origin (47.397742, 8.545594,
# 488 m) shifted 10 m east per UAV. Ports (ArduPilot's scheme, 10 per instance): SERIAL0
# TCP 5760 + 10 i, SERIAL1 TCP 5762 + 10 i (a second client, e.g. a read-back). Connect
# with e.g.  parallax upload --vehicle tcp:127.0.0.1:5780 --plan plan.json --id 3
# (ArduPilot's SITL listens on every interface and has no option to choose one: keep it
# on a host whose firewall closes these ports, as any SITL.)
#
# The script prints one line per UAV once its SERIAL0 listens, then "all N instances
# listening", then waits. It exits 1 as soon as an instance dies (at start or later),
# naming it and stopping the others; Ctrl-C or SIGTERM stops them all and exits 0.
#
# Environment:
#   PARALLAX_SITL_DIR   folder with ardupilot/arducopter, arduplane and their
#                       *-defaults.parm (default: ../shared/sitl from the project root)
#   ARDUPILOT_BIN       folder with arducopter/arduplane instead (a source build's
#                       build/sitl/bin); defaults then from ARDUPILOT_DIR/Tools/autotest
#   PARALLAX_SITL_FIRST_INSTANCE   instance of UAV 1 (default 0)
#   PARALLAX_SITL_WORKDIR          where the working folders go
#                                  (default ${TMPDIR:-/tmp}/parallax-sitl)
#   PARALLAX_SITL_START_TIMEOUT    seconds an instance may take to listen (default 60)
set -uo pipefail

usage="usage: launch.sh copter|plane N [speedup]"
vehicle="${1:-}"
count="${2:-}"
speedup="${3:-1}"
here="$(cd "$(dirname "$0")" && pwd)"
root="$(cd "$here/../.." && pwd)"
first="${PARALLAX_SITL_FIRST_INSTANCE:-0}"
workroot="${PARALLAX_SITL_WORKDIR:-${TMPDIR:-/tmp}/parallax-sitl}"
start_timeout="${PARALLAX_SITL_START_TIMEOUT:-60}"

die() { echo "launch.sh: $*" >&2; exit 2; }
case "$vehicle" in
  copter) model=quad; defaults_name=copter-defaults.parm; autotest_defaults=default_params/copter.parm ;;
  plane) model=plane; defaults_name=plane-defaults.parm; autotest_defaults=models/plane.parm ;;
  *) die "vehicle must be copter or plane ($usage)" ;;
esac
[[ "$count" =~ ^[0-9]+$ ]] && (( count >= 1 && count <= 19 )) \
  || die "N must be 1..19 (vehicles/uav01..19.parm) ($usage)"
[[ "$speedup" =~ ^[0-9]+([.][0-9]+)?$ ]] || die "speedup must be a number ($usage)"
[[ "$first" =~ ^[0-9]+$ ]] || die "PARALLAX_SITL_FIRST_INSTANCE must be a number"

if [[ -n "${ARDUPILOT_BIN:-}" ]]; then
  binary="$ARDUPILOT_BIN/ardu$vehicle"
  defaults="${ARDUPILOT_DIR:-$HOME/ardupilot}/Tools/autotest/$autotest_defaults"
else
  sitl="${PARALLAX_SITL_DIR:-$root/../shared/sitl}"
  binary="$sitl/ardupilot/ardu$vehicle"
  defaults="$sitl/ardupilot/$defaults_name"
fi
[[ -x "$binary" ]] || die "no SITL binary at $binary (set PARALLAX_SITL_DIR or ARDUPILOT_BIN)"
[[ -f "$defaults" ]] || die "no default parameters at $defaults"

pids=()
names=()
stopping=0
stop_all() {
  for p in "${pids[@]}"; do kill "$p" 2>/dev/null; done
  for p in "${pids[@]}"; do wait "$p" 2>/dev/null; done
}
on_signal() { stopping=1; stop_all; echo "stopped ${#pids[@]} instances"; exit 0; }
trap on_signal INT TERM

listening() {  # is TCP port $1 listening (state 0A) in /proc/net/tcp or tcp6?
  local hex
  hex=$(printf '%04X' "$1")
  grep -qE "^ *[0-9]+: [0-9A-F]+:$hex [0-9A-F]+:0000 0A " /proc/net/tcp /proc/net/tcp6 2>/dev/null
}

for (( k = 1; k <= count; k++ )); do
  i=$(( first + k - 1 ))
  port=$(( 5760 + 10 * i ))
  if listening "$port"; then
    stop_all
    die "TCP port $port (instance $i) is already in use: another SITL? (set PARALLAX_SITL_FIRST_INSTANCE)"
  fi
  lon=$(awk -v k="$k" 'BEGIN { printf "%.7f", 8.545594 + (k - 1) * 10.0 / (6378137 * cos(47.397742 * atan2(0, -1) / 180)) * 180 / atan2(0, -1) }')
  workdir="$workroot/ardupilot-$vehicle-uav$(printf %02d "$k")"
  mkdir -p "$workdir"
  params="$defaults,$here/$vehicle.parm,$(printf "%s/vehicles/uav%02d.parm" "$here" "$k")"
  ( cd "$workdir" && exec "$binary" --model "$model" --speedup "$speedup" \
      --home "47.397742,$lon,488,0" --defaults "$params" -I "$i" --sysid "$k" --wipe \
      > "$workdir/sitl.log" 2>&1 ) &
  pids+=("$!")
  names+=("UAV $k (instance $i, pid $!, log $workdir/sitl.log)")
done

# every instance must listen on SERIAL0 in time, and stay alive meanwhile
for (( k = 1; k <= count; k++ )); do
  i=$(( first + k - 1 ))
  port=$(( 5760 + 10 * i ))
  pid="${pids[$((k - 1))]}"
  waited=0
  until listening "$port"; do
    if ! kill -0 "$pid" 2>/dev/null; then
      echo "launch.sh: ${names[$((k - 1))]} died at start:" >&2
      tail -n 5 "$workroot/ardupilot-$vehicle-uav$(printf %02d "$k")/sitl.log" >&2
      stop_all
      exit 1
    fi
    if (( waited >= start_timeout * 10 )); then
      echo "launch.sh: ${names[$((k - 1))]} did not listen on TCP $port within ${start_timeout} s" >&2
      stop_all
      exit 1
    fi
    sleep 0.1
    waited=$(( waited + 1 ))
  done
  echo "UAV $k: sysid $k, instance $i, tcp:127.0.0.1:$port (SERIAL1 $(( port + 2 ))), pid $pid"
done
echo "all $count instances listening (speed-up $speedup); Ctrl-C stops them"

# watch: the first instance to end ends the formation
wait -n -p ended "${pids[@]}"
status=$?
(( stopping )) && exit 0
for (( j = 0; j < ${#pids[@]}; j++ )); do
  [[ "${pids[$j]}" == "${ended:-}" ]] && echo "launch.sh: ${names[$j]} exited with status $status; stopping the others" >&2
done
stop_all
exit 1
