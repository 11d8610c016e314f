#!/usr/bin/env bash
# Upload every UAV's mission of a plan to running SITL instances, read back, compare.
#
#   parallax check sitl_configs/scenarios/altitude-exp1.toml --json /tmp/plan.json
#   sitl_configs/upload_formation.sh /tmp/plan.json ardupilot   # or px4
#
# UAV id k goes to instance k-1 (launch.sh numbering): ArduPilot tcp:127.0.0.1:5760+10(k-1),
# PX4 udpin:127.0.0.1:14540+(k-1). Extra arguments go to `parallax upload`
# (e.g. --start, --backend mavsdk, --altitude-frame amsl). Exit status: number of failures.
set -uo pipefail

plan="${1:?usage: upload_formation.sh PLAN.json ardupilot|px4 [parallax upload args]}"
autopilot="${2:?usage: upload_formation.sh PLAN.json ardupilot|px4 [parallax upload args]}"
shift 2
parallax="${PARALLAX:-parallax}"
ids=$(python3 -c "
import json, sys
d = json.load(open(sys.argv[1]))
uavs = d.get('uavs') or d['paper_optimum']['uavs']
print(' '.join(str(u['id']) for u in uavs))" "$plan")
failures=0
for id in $ids; do
  i=$(( id - 1 ))
  case "$autopilot" in
    ardupilot) url="tcp:127.0.0.1:$(( 5760 + 10 * i ))" ;;
    px4) url="udpin:127.0.0.1:$(( 14540 + i ))" ;;
    *) echo "autopilot must be ardupilot or px4" >&2; exit 2 ;;
  esac
  echo "== UAV $id -> $url"
  "$parallax" upload --vehicle "$url" --plan "$plan" --id "$id" --target-system "$id" "$@" \
    || failures=$(( failures + 1 ))
done
echo "$failures failure(s)"
exit "$failures"
