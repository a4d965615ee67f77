#!/usr/bin/env bash
# Builds the CPU image, starts deploy/docker-compose.cpu.yml (one container per service), waits for the
# containers' own health checks (hislam_healthcheck), and runs the thin client from a container of the same
# image on the compose network: it streams the embedded synthetic room to the tracker container, pulls the
# trajectory and the mesh, and hislam_eval scores them against the room's ground truth. Then checks that a
# request without the token is refused (UNAUTHENTICATED), stops the deployment with SIGTERM (compose's stop
# signal) and checks that every service drained and exited with status 0.
#
#   bash scripts/docker_check.sh            # needs a Docker engine and docker-compose; not run in CI
#
# Environment: HISLAM_CHECK_OUT (default out/docker_check), HISLAM_CHECK_FRAMES (default 90),
# HISLAM_SKIP_IMAGE_BUILD=1 (use an hislam:cpu image built before), DOCKER_BUILD_ARGS (extra `docker build`
# arguments, e.g. "--network host" where the engine's default network cannot reach Debian's mirror).
set -euo pipefail
cd "$(dirname "$0")/.."

out=$(realpath -m "${HISLAM_CHECK_OUT:-out/docker_check}")
frames=${HISLAM_CHECK_FRAMES:-90}
project=hislam_check
compose=(docker-compose -p "$project" -f deploy/docker-compose.cpu.yml)
# Only a folder this script made (marked) or an empty one is cleared.
if [ -d "$out" ] && [ -n "$(ls -A "$out")" ] && [ ! -f "$out/.docker_check" ]; then
  echo "$out exists and was not made by docker_check.sh; choose another HISLAM_CHECK_OUT" >&2; exit 1
fi
rm -rf "$out" && mkdir -p "$out" && touch "$out/.docker_check"

if [ "${HISLAM_SKIP_IMAGE_BUILD:-0}" != 1 ]; then
  echo "--- docker build -f docker/Dockerfile.cpu -t hislam:cpu ."
  t0=$(date +%s)
  # shellcheck disable=SC2086  # DOCKER_BUILD_ARGS is a list of arguments
  DOCKER_BUILDKIT=${DOCKER_BUILDKIT:-0} docker build ${DOCKER_BUILD_ARGS:-} -f docker/Dockerfile.cpu \
    -t hislam:cpu . > "$out/image_build.log" 2>&1 || { tail -30 "$out/image_build.log"; exit 1; }
  echo "image_build_seconds $(( $(date +%s) - t0 ))"
fi
docker image inspect hislam:cpu --format 'image hislam:cpu {{.Id}} {{.Size}} bytes' 

HISLAM_TOKEN=$(head -c 24 /dev/urandom | od -An -tx1 | tr -d ' \n')
export HISLAM_TOKEN
cleanup() { "${compose[@]}" down --timeout 30 > "$out/compose_down.log" 2>&1 || true; }
trap cleanup EXIT
"${compose[@]}" up -d --no-build > "$out/compose_up.log" 2>&1 || { cat "$out/compose_up.log"; exit 1; }

services=(mapper backend tracker)
declare -A container
for name in "${services[@]}"; do
  container[$name]=$("${compose[@]}" ps -q "$name")
  [ -n "${container[$name]}" ] || { echo "no container for $name" >&2; cat "$out/compose_up.log"; exit 1; }
done
health() { docker inspect -f '{{.State.Health.Status}}' "${container[$1]}"; }
for name in "${services[@]}"; do
  for _ in $(seq 120); do
    [ "$(health "$name")" = healthy ] && break
    sleep 1
  done
  status=$(health "$name")
  echo "    $name container ${container[$name]:0:12}: $status"
  [ "$status" = healthy ] || { "${compose[@]}" logs --no-color "$name" | tail -20; exit 1; }
done

# The client in a container of its own on the deployment's network, as a device on that network would be.
network="${project}_default"
run_client() {
  # As the caller's user, so that the outputs stay theirs to delete.
  docker run --rm --network "$network" --user "$(id -u):$(id -g)" -e HOME=/tmp -e HISLAM_TOKEN \
    -v "$out:/out" hislam:cpu bash -c "set -o pipefail; $1"
}
echo "--- hislam_client (its own container) streams $frames frames of the synthetic room to tracker:50051"
run_client "hislam_synth --config /etc/hislam/synth_default.yaml --out /out/sequence > /dev/null &&
  hislam_client --server tracker:50051 run --dataset /out/sequence --format replica --max-frames $frames \
    --out /out/client > /out/client.log 2>&1 && tail -1 /out/client.log &&
  hislam_eval ate --gt /out/sequence/groundtruth.txt --est /out/client/traj_full.txt \
    --write-alignment /out/client/gt_from_trajectory.txt | grep -E '^ate_(rmse|mean)_m' &&
  hislam_eval mesh --est /out/client/mesh.ply --gt /out/sequence/mesh.ply \
    --transform /out/client/gt_from_trajectory.txt | grep -E '^acc_cm'" ||
  { echo "the client run or its scoring failed" >&2; tail -20 "$out/client.log" 2>/dev/null; exit 1; }

echo "--- a request without the token"
if run_client "HISLAM_TOKEN= hislam_client --server tracker:50051 trajectory --session none --out /tmp/t.txt" \
  > "$out/no_token.log" 2>&1; then
  echo "a request without the token was accepted"; exit 1
fi
grep -q UNAUTHENTICATED "$out/no_token.log" || { cat "$out/no_token.log"; exit 1; }
echo "    refused: $(grep -o 'UNAUTHENTICATED.*' "$out/no_token.log")"

echo "--- docker-compose stop (SIGTERM, graceful drain)"
"${compose[@]}" stop > "$out/compose_stop.log" 2>&1 || { cat "$out/compose_stop.log"; exit 1; }
"${compose[@]}" logs --no-color > "$out/services.log" 2>&1
for name in "${services[@]}"; do
  code=$(docker inspect -f '{{.State.ExitCode}}' "${container[$name]}")
  # The service's own log line (Compose v1 and v2 prefix it differently).
  drained=$(grep -c "\"service\": \"hislam_${name}\", \"event\": \"draining\"" "$out/services.log" || true)
  echo "    $name exit status $code, draining events $drained"
  [ "$code" = 0 ] && [ "$drained" -ge 1 ] || exit 1
done
echo "docker_check passed; outputs in $out (client/, services.log)"
