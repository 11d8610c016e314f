#!/usr/bin/env bash
# Launch N PX4 SITL instances for a parallax formation.
#
#   sitl_configs/px4/launch.sh 6          # experiment 1 (SIH quadcopters, no simulator GUI)
#   sitl_configs/px4/launch.sh 19 gz      # experiment 3 with Gazebo x500 models
#
# Needs a built PX4 checkout: PX4_DIR (default ~/PX4-Autopilot) with
# build/px4_sitl_default (`make px4_sitl` once).
# Instance i (0-based) is UAV i+1. PX4 derives from the instance:
#   MAV_SYS_ID = i + 1
#   MAVLink "offboard/API" link: the vehicle sends to UDP 14540+i   → connect with
#       parallax upload --vehicle udpin:127.0.0.1:$((14540+i)) ...  (or MAVSDK udpin://…)
#   MAVLink GCS link: UDP 18570+i (QGroundControl listens on 14550)
# mission.params is applied to each instance once it is up.
set -euo pipefail

count="${1:?usage: launch.sh N [sih|gz]}"
mode="${2:-sih}"
here="$(cd "$(dirname "$0")" && pwd)"
px4="${PX4_DIR:-$HOME/PX4-Autopilot}"
build="$px4/build/px4_sitl_default"
[[ -x "$build/bin/px4" ]] || { echo "no $build/bin/px4 (set PX4_DIR, run make px4_sitl)" >&2; exit 2; }
if (( count < 1 || count > 19 )); then echo "N must be 1..19" >&2; exit 2; fi

pids=()
cleanup() { for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done; }
trap cleanup EXIT INT TERM

export PX4_HOME_LAT=47.397742 PX4_HOME_LON=8.545594 PX4_HOME_ALT=488.0
for (( i = 0; i < count; i++ )); do
  workdir="${TMPDIR:-/tmp}/parallax-sitl/px4-$i"
  mkdir -p "$workdir"
  if [[ "$mode" == gz ]]; then
    env_vars=(PX4_SYS_AUTOSTART=4001 PX4_SIM_MODEL=gz_x500 PX4_GZ_MODEL_POSE="0,$(( 3 * i ))")
    (( i > 0 )) && env_vars+=(PX4_GZ_STANDALONE=1)
  else
    env_vars=(PX4_SYS_AUTOSTART=10040 PX4_SIM_MODEL=sihsim_quadx)
  fi
  ( cd "$workdir" && env "${env_vars[@]}" "$build/bin/px4" -i "$i" -d "$build/etc" \
      > "$workdir/px4.log" 2>&1 ) &
  pids+=("$!")
  echo "UAV $(( i + 1 )): MAV_SYS_ID $(( i + 1 )), instance $i, udpin:127.0.0.1:$(( 14540 + i )) (log $workdir/px4.log)"
done

sleep 10
for (( i = 0; i < count; i++ )); do
  grep -Ev '^\s*(#|$)' "$here/mission.params" | while read -r name value; do
    "$build/bin/px4-param" --instance "$i" set "$name" "$value" > /dev/null || \
      echo "instance $i: could not set $name" >&2
  done
done
echo "parameters applied; Ctrl-C stops the instances"
wait
