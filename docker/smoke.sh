#!/usr/bin/env bash
# Build the image, run it, and check it serves: /readyz within 60 s, a scan founds a room and
# the same scan is recognized in it, `docker stop` ends it within 10 s with exit code 0.
# Needs a Docker engine and the base image (docker pull python:3.11.11-slim-bookworm).
# Not part of `make test` (a build takes minutes). From the repository root:
#   bash docker/smoke.sh            # prints the build time, the image size, each check
set -euo pipefail
cd "$(dirname "$0")/.."
TAG="${TAG:-roomrec:smoke}"
PORT="${PORT:-18080}"
NAME="roomrec-smoke-$$"
TOKEN="smoke-$(od -An -N16 -tx1 /dev/urandom | tr -d ' \n')"

t0=$(date +%s)
docker build -q -f docker/Dockerfile -t "$TAG" --build-arg GIT_SHA="$(git rev-parse HEAD)" . >/dev/null
echo "built $TAG in $(( $(date +%s) - t0 )) s, $(docker image inspect "$TAG" --format '{{.Size}}' | awk '{printf "%.0f MB", $1 / 1e6}')"

docker run -d --name "$NAME" -p "127.0.0.1:$PORT:8080" -e ROOMREC_ADMIN_TOKEN="$TOKEN" "$TAG" >/dev/null
trap 'docker rm -f "$NAME" >/dev/null 2>&1 || true' EXIT
t0=$(date +%s)
until [ "$(curl -s -o /dev/null -w '%{http_code}' "http://127.0.0.1:$PORT/readyz")" = 200 ]; do
  if [ $(( $(date +%s) - t0 )) -ge 60 ]; then
    echo "not ready within 60 s:"; docker logs --tail 20 "$NAME"; exit 1
  fi
  sleep 0.5
done
echo "ready in $(( $(date +%s) - t0 )) s"

# A 10 m x 7 m room's walls, a point every 0.25 m, as the scan's groundplane features.
SCAN=$(python3 -c '
import json
walls = [(x / 4, 0.0) for x in range(41)] + [(x / 4, 7.0) for x in range(41)]
walls += [(0.0, y / 4) for y in range(1, 28)] + [(10.0, y / 4) for y in range(1, 28)]
print(json.dumps({"robot_id": "smoke", "points": walls}))')
for want in new_room recognized; do
  got=$(curl -s -X POST "http://127.0.0.1:$PORT/v1/scans" -H "Authorization: Bearer $TOKEN" \
    -H 'Content-Type: application/json' -d "$SCAN" \
    | python3 -c 'import json, sys; print(json.load(sys.stdin).get("outcome"))')
  [ "$got" = "$want" ] || { echo "a scan answered $got, not $want"; docker logs --tail 20 "$NAME"; exit 1; }
  echo "scan: $got"
done

t0=$(date +%s)
docker stop "$NAME" >/dev/null
code=$(docker inspect "$NAME" --format '{{.State.ExitCode}}')
echo "stopped in $(( $(date +%s) - t0 )) s, exit code $code"
[ "$code" = 0 ]
