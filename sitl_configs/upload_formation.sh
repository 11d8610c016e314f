#!/usr/bin/env bash
# Upload every UAV's mission of a plan to running SITL instances, read back, compare.
#
#   parallax plan sitl_configs/scenarios/altitude-exp1.toml --json /tmp/plan.json
#   sitl_configs/upload_formation.sh /tmp/plan.json ardupilot   # or px4
#
# (a `parallax check … --json` report works too: its paper_optimum is the plan.)
# UAV id k goes to the instance launch.sh gave it: i = FIRST + k - 1, ArduPilot
# tcp:127.0.0.1:5760+10i, PX4 udpin:127.0.0.1:14540+i (FIRST: $PARALLAX_SITL_FIRST_INSTANCE,
# default 0, as for launch.sh). Extra arguments go to `parallax upload` (e.g. --start,
# --backend mavsdk, --altitude-frame amsl, --heading target). `parallax` is the project's
# .venv/bin/parallax when it exists, else the one on PATH, or $PARALLAX. Each upload waits
# for its vehicle's fix and home (--ready-timeout, 120 s by default: a cold start).
# Exit status: the number of UAVs that failed (2 on bad arguments).
set -uo pipefail

usage="usage: upload_formation.sh PLAN.json ardupilot|px4 [parallax upload args]"
plan="${1:-}"
autopilot="${2:-}"
[[ -f "$plan" ]] || { echo "no plan file ${plan:-given} ($usage)" >&2; exit 2; }
[[ "$autopilot" == ardupilot || "$autopilot" == px4 ]] || { echo "$usage" >&2; exit 2; }
shift 2
here="$(cd "$(dirname "$0")" && pwd)"
first="${PARALLAX_SITL_FIRST_INSTANCE:-0}"
if [[ -n "${PARALLAX:-}" ]]; then
  parallax="$PARALLAX"
elif [[ -x "$here/../.venv/bin/parallax" ]]; then
  parallax="$here/../.venv/bin/parallax"
else
  parallax="$(command -v parallax)" || { echo "no parallax: activate the project's .venv or set PARALLAX" >&2; exit 2; }
fi
python="$(dirname "$parallax")/python"
[[ -x "$python" ]] || python=python3
ids=$("$python" -c "
import json, sys
d = json.load(open(sys.argv[1]))
uavs = d.get('uavs') or d['paper_optimum']['uavs']
print(' '.join(str(u['id']) for u in uavs))" "$plan") || { echo "cannot read UAV ids from $plan" >&2; exit 2; }
failures=0
for id in $ids; do
  i=$(( first + id - 1 ))
  case "$autopilot" in
    ardupilot) url="tcp:127.0.0.1:$(( 5760 + 10 * i ))" ;;
    px4) url="udpin:127.0.0.1:$(( 14540 + i ))" ;;
  esac
  echo "== UAV $id -> $url"
  "$parallax" upload --vehicle "$url" --plan "$plan" --id "$id" --target-system "$id" "$@" \
    || failures=$(( failures + 1 ))
done
echo "$failures failure(s)"
exit "$failures"
