#!/usr/bin/env bash
# Launch N PX4 SITL instances (SIH quadcopters, no simulator GUI) for a parallax
# formation, directly, apply mission.params to each, and watch them.
#
#   sitl_configs/px4/launch.sh 6            # experiment 1
#   PX4_SIM_SPEED_FACTOR=10 sitl_configs/px4/launch.sh 1
#   PX4_DIR=~/PX4-Autopilot sitl_configs/px4/launch.sh 6 gz   # Gazebo x500 models instead
#                                            # of SIH (needs a gz build; not run by the tests)
#
# UAV k (1..N) runs as PX4 instance i = FIRST + k - 1 (0..9: PX4 gives instances above
# 9 one shared API port) in its own working folder, with MAV_SYS_ID = k (PX4's start
# script would set i + 1: the working folder gets a copy of etc/ that sets k), at its own home:
# the scenarios' origin (47.397742, 8.545594, 488 m) shifted 10 m east per UAV. PX4 sends
# its API/offboard MAVLink stream to UDP 14540 + i on 127.0.0.1: connect with
#   parallax upload --vehicle udpin:127.0.0.1:$((14540 + i)) --plan plan.json --id k
# (MAVSDK: udpin://127.0.0.1:…); its GCS link listens on UDP 18570 + i.
#
# Every name in mission.params is checked against the running PX4 (px4-param show) and
# set; an unknown name stops the launch (PX4's own `param set` reports success for it).
# The script prints one line per UAV once its parameters are set, then waits; it exits 1
# as soon as an instance dies, stopping the others, and 0 on Ctrl-C or SIGTERM, after
# stopping every px4 process it started (px4 itself, not a wrapping shell).
#
# Environment:
#   PARALLAX_SITL_DIR   folder with px4/bin/px4 and px4/etc (default: ../shared/sitl
#                       from the project root); or PX4_DIR, a built PX4-Autopilot checkout
#                       (build/px4_sitl_default)
#   PARALLAX_SITL_FIRST_INSTANCE   instance of UAV 1 (default 0)
#   PARALLAX_SITL_WORKDIR          where the working folders go
#                                  (default ${TMPDIR:-/tmp}/parallax-sitl)
#   PX4_SIM_SPEED_FACTOR           SIH speed-up (default 1)
#   PARALLAX_SITL_START_TIMEOUT    seconds an instance may take to start (default 60)
set -uo pipefail

usage="usage: launch.sh N [sih|gz]"
count="${1:-}"
mode="${2:-sih}"
here="$(cd "$(dirname "$0")" && pwd)"
root="$(cd "$here/../.." && pwd)"
first="${PARALLAX_SITL_FIRST_INSTANCE:-0}"
workroot="${PARALLAX_SITL_WORKDIR:-${TMPDIR:-/tmp}/parallax-sitl}"
start_timeout="${PARALLAX_SITL_START_TIMEOUT:-60}"

die() { echo "launch.sh: $*" >&2; exit 2; }
[[ "$count" =~ ^[0-9]+$ ]] && (( count >= 1 && count <= 10 )) || die "N must be 1..10 ($usage)"
[[ "$mode" == sih || "$mode" == gz ]] || die "the simulator must be sih or gz ($usage)"
[[ "$mode" == sih || -n "${PX4_DIR:-}" ]] || die "gz needs a PX4-Autopilot build with Gazebo: set PX4_DIR"
[[ "$first" =~ ^[0-9]+$ ]] && (( first + count <= 10 )) \
  || die "instances FIRST..FIRST+N-1 must be within 0..9 (PARALLAX_SITL_FIRST_INSTANCE=$first)"
if [[ -n "${PX4_DIR:-}" ]]; then
  px4_bin="$PX4_DIR/build/px4_sitl_default/bin"
  px4_etc="$PX4_DIR/build/px4_sitl_default/etc"
else
  sitl="${PARALLAX_SITL_DIR:-$root/../shared/sitl}"
  px4_bin="$sitl/px4/bin"
  px4_etc="$sitl/px4/etc"
fi
[[ -x "$px4_bin/px4" && -d "$px4_etc" ]] || die "no PX4 SITL at $px4_bin (set PARALLAX_SITL_DIR or PX4_DIR)"
params=()
while read -r name value; do
  [[ -z "$name" || "$name" == \#* ]] && continue
  params+=("$name" "$value")
done < "$here/mission.params"

pids=()
names=()
stopping=0
stop_all() {
  for p in "${pids[@]}"; do kill "$p" 2>/dev/null; done
  for p in "${pids[@]}"; do wait "$p" 2>/dev/null; done
}
on_signal() { stopping=1; stop_all; echo "stopped ${#pids[@]} px4 instances"; exit 0; }
trap on_signal INT TERM
fail() { echo "launch.sh: $*" >&2; stop_all; exit 1; }

# PX4 finds its px4-<module> commands next to the binary it was started as: a folder of
# links to the one px4 binary (a read-only or copied build may have lost its own links)
make_bin() {
  mkdir -p "$1"
  for f in "$px4_bin"/*; do
    n=$(basename "$f")
    if [[ "$n" == px4 || "$(head -c 4 "$f" 2>/dev/null)" == px4 ]]; then
      ln -sfn "$px4_bin/px4" "$1/$n"
    else
      ln -sfn "$f" "$1/$n"
    fi
  done
}

# PX4's start script sets MAV_SYS_ID = instance + 1 at every start, before MAVLink runs
make_etc() {  # $1: the copy, $2: the system id
  rm -rf "$1"
  cp -r "$px4_etc" "$1"
  chmod -R u+w "$1"
  sed -i "s/^param set MAV_SYS_ID .*/param set MAV_SYS_ID $2/" "$1/init.d-posix/rcS"
  grep -q "^param set MAV_SYS_ID $2\$" "$1/init.d-posix/rcS" || fail "cannot set MAV_SYS_ID in $1"
}

for (( k = 1; k <= count; k++ )); do
  i=$(( first + k - 1 ))
  lon=$(awk -v k="$k" 'BEGIN { printf "%.7f", 8.545594 + (k - 1) * 10.0 / (6378137 * cos(47.397742 * atan2(0, -1) / 180)) * 180 / atan2(0, -1) }')
  workdir="$workroot/px4-uav$(printf %02d "$k")"
  rm -rf "$workdir"
  make_bin "$workdir/bin"
  make_etc "$workdir/rootfs-etc" "$k"
  if [[ "$mode" == gz ]]; then
    sim=(PX4_SYS_AUTOSTART=4001 PX4_SIM_MODEL=gz_x500 PX4_GZ_MODEL_POSE="0,$(( 3 * (k - 1) ))")
    (( k > 1 )) && sim+=(PX4_GZ_STANDALONE=1)
  else
    sim=(PX4_SYS_AUTOSTART=10040 PX4_SIM_MODEL=sihsim_quadx)
  fi
  ( cd "$workdir" && exec env "${sim[@]}" \
      PX4_HOME_LAT=47.397742 PX4_HOME_LON="$lon" PX4_HOME_ALT=488 \
      "$workdir/bin/px4" -i "$i" -d "$workdir/rootfs-etc" > "$workdir/px4.log" 2>&1 ) &
  pids+=("$!")
  names+=("UAV $k (instance $i, pid $!, log $workdir/px4.log)")
done

for (( k = 1; k <= count; k++ )); do
  i=$(( first + k - 1 ))
  pid="${pids[$((k - 1))]}"
  param="$workroot/px4-uav$(printf %02d "$k")/bin/px4-param"
  waited=0
  until "$param" --instance "$i" show MAV_SYS_ID 2>/dev/null | grep -q "MAV_SYS_ID"; do
    kill -0 "$pid" 2>/dev/null || fail "${names[$((k - 1))]} died at start"
    (( waited >= start_timeout * 10 )) && fail "${names[$((k - 1))]} did not start in ${start_timeout} s"
    sleep 0.1
    waited=$(( waited + 1 ))
  done
  known="$workroot/px4-uav$(printf %02d "$k")/parameters.txt"
  "$param" --instance "$i" show -a > "$known" 2>&1
  for (( j = 0; j < ${#params[@]}; j += 2 )); do
    name="${params[$j]}"
    grep -qE "^[x+* ]+ $name \[" "$known" \
      || fail "$name (mission.params) is not a parameter of this PX4 (see $known)"
    "$param" --instance "$i" set "$name" "${params[$((j + 1))]}" > /dev/null \
      || fail "instance $i: could not set $name"
  done
  echo "UAV $k: MAV_SYS_ID $k, instance $i, udpin:127.0.0.1:$(( 14540 + i )), pid $pid"
done
echo "all $count instances up, mission.params applied (speed-up ${PX4_SIM_SPEED_FACTOR:-1}); Ctrl-C stops them"

wait -n -p ended "${pids[@]}"
status=$?
(( stopping )) && exit 0
for (( j = 0; j < ${#pids[@]}; j++ )); do
  [[ "${pids[$j]}" == "${ended:-}" ]] && echo "launch.sh: ${names[$j]} exited with status $status; stopping the others" >&2
done
stop_all
exit 1
