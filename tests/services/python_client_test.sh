#!/usr/bin/env bash
# PythonClient.StreamsARoomOverTlsAndGetsTrajectoryAndMesh: the independent Python client
# (clients/python/hislam_client.py, generated from proto/ only) against hislam_tracker + hislam_mapper as
# separate processes on ephemeral loopback ports, both serving TLS with a certificate made here and the
# tracker reaching the mapper over TLS. Checks: grpc.health.v1 SERVING on both over TLS (the Python client's
# health and the project's hislam_healthcheck --tls-ca, as a TLS deployment's probes run it, with and
# without --tls-server-name; an empty CA file is an error, not a fall-back to the system roots); a plaintext
# connection and a request without the token are refused; a 40-frame generated room streamed as its JPEG
# files' bytes gives all answers, ATE < 2 cm and mesh precision > 70 %; SIGTERM stops both cleanly.
# Usage: python_client_test.sh PYTHON TRACKER MAPPER SYNTH EVAL SOURCE_DIR HEALTHCHECK
set -euo pipefail
python=$1 tracker=$2 mapper=$3 synth=$4 evaluate=$5 source=$6 healthcheck=$7
client="$python $source/clients/python/hislam_client.py"
dir=$(mktemp -d "${TMPDIR:-/tmp}/hislam_pyclient.XXXXXX")
pids=()
cleanup() {
  for pid in "${pids[@]}"; do kill -KILL "$pid" 2>/dev/null || true; done
  rm -rf "$dir"
}
trap cleanup EXIT
fail() { echo "FAILED: $*"; for f in "$dir"/*.log; do echo "== $f"; tail -n 20 "$f"; done; exit 1; }

echo "python-client-token-51c9" > "$dir/token"
openssl req -x509 -newkey rsa:2048 -nodes -keyout "$dir/key.pem" -out "$dir/cert.pem" -days 1 \
  -subj "/CN=localhost" -addext "subjectAltName=IP:127.0.0.1,DNS:localhost" 2> "$dir/openssl.log" ||
  fail "openssl could not make a certificate"
tls=(--tls-cert "$dir/cert.pem" --tls-key "$dir/key.pem")
config="$source/deploy/config/demo_cpu.yaml"

wait_port() {  # file -> the port of its "listening <port>" line (120 s: a loaded machine loads libtorch slowly)
  local port
  for _ in $(seq 1200); do
    port=$(awk '/^listening/{print $2}' "$1" 2>/dev/null)
    if [ -n "$port" ]; then echo "$port"; return 0; fi
    sleep 0.1
  done
  return 1
}
"$mapper" --listen 127.0.0.1:0 --config "$config" --token-file "$dir/token" "${tls[@]}" \
  > "$dir/mapper.out" 2> "$dir/mapper.log" &
pids+=($!)
mapper_port=$(wait_port "$dir/mapper.out") || fail "the mapper reported no port"
"$tracker" --listen 127.0.0.1:0 --config "$config" --token-file "$dir/token" "${tls[@]}" \
  --tls-roots "$dir/cert.pem" --mapper "127.0.0.1:$mapper_port" > "$dir/tracker.out" 2> "$dir/tracker.log" &
pids+=($!)
tracker_port=$(wait_port "$dir/tracker.out") || fail "the tracker reported no port"

secure=(--server "127.0.0.1:$tracker_port" --tls-ca "$dir/cert.pem" --stub-cache "$dir/stubs")
# The tracker prints its port before it serves: it first waits for the mapper (NOT_SERVING until then).
for port in "$mapper_port" "$tracker_port"; do
  status=""
  for _ in $(seq 60); do
    status=$($client --server "127.0.0.1:$port" --tls-ca "$dir/cert.pem" health 2> /dev/null || true)
    [ "$status" = "SERVING" ] && break
    sleep 0.5
  done
  [ "$status" = "SERVING" ] || fail "health on port $port over TLS: '$status'"
done
if $client --server "127.0.0.1:$tracker_port" health > "$dir/plain.txt" 2>&1; then
  fail "a plaintext connection to the TLS tracker was answered"
fi
for port in "$mapper_port" "$tracker_port"; do
  [ "$("$healthcheck" "127.0.0.1:$port" --tls-ca "$dir/cert.pem" 2> "$dir/healthcheck.log")" = SERVING ] ||
    fail "hislam_healthcheck --tls-ca on port $port: $(cat "$dir/healthcheck.log")"
done
if "$healthcheck" "127.0.0.1:$tracker_port" > /dev/null 2>&1; then
  fail "hislam_healthcheck without TLS reported the TLS tracker healthy"
fi
[ "$("$healthcheck" "127.0.0.1:$tracker_port" --tls-ca "$dir/cert.pem" --tls-server-name localhost 2>&1)" = SERVING ] ||
  fail "hislam_healthcheck --tls-server-name localhost"
if "$healthcheck" "127.0.0.1:$tracker_port" --tls-ca "$dir/cert.pem" --tls-server-name other.example > /dev/null 2>&1; then
  fail "hislam_healthcheck accepted a certificate for another name"
fi
: > "$dir/empty.pem"
code=0; "$healthcheck" "127.0.0.1:$tracker_port" --tls-ca "$dir/empty.pem" > /dev/null 2>&1 || code=$?
[ "$code" = 1 ] || fail "hislam_healthcheck with an empty CA file exited $code, not 1"

"$synth" --config "$source/deploy/config/synth_default.yaml" --out "$dir/room" --width 320 --height 240 \
  --seed 1 > /dev/null || fail "hislam_synth"
if $client "${secure[@]}" run --dataset "$dir/room" --max-frames 3 --out "$dir/no_token" > "$dir/no_token.log" 2>&1; then
  fail "a session without the token was created"
fi
grep -q UNAUTHENTICATED "$dir/no_token.log" || fail "no UNAUTHENTICATED for a missing token: $(cat "$dir/no_token.log")"

$client "${secure[@]}" --token-file "$dir/token" run --dataset "$dir/room" --max-frames 40 --out "$dir/out" \
  > "$dir/client.log" 2>&1 || fail "the client run failed: $(tail -n 5 "$dir/client.log")"
summary=$(cat "$dir/out/summary.json")
echo "$summary"
field() { "$python" -c "import json,sys; print(json.load(open(sys.argv[1]))[sys.argv[2]])" "$dir/out/summary.json" "$1"; }
[ "$(field frames_answered)" = 40 ] || fail "frames answered: $(field frames_answered)"
[ "$(field frames_rejected)" = 0 ] || fail "frames rejected: $(field frames_rejected)"
[ "$(field trajectory_poses)" = 40 ] || fail "trajectory poses: $(field trajectory_poses)"

ate=$("$evaluate" ate --gt "$dir/room/groundtruth.txt" --est "$dir/out/traj_full.txt" \
  --write-alignment "$dir/alignment.txt" | awk '/^ate_rmse_m/{print $2}')
mesh=$("$evaluate" mesh --est "$dir/out/mesh.ply" --gt "$dir/room/mesh.ply" --transform "$dir/alignment.txt" | tail -n 1)
precision=$(echo "$mesh" | awk '{for (i = 1; i < NF; ++i) if ($i == "precision") print $(i + 1)}')
echo "ate_m $ate mesh $mesh"
awk -v a="$ate" 'BEGIN { exit !(a > 0 && a < 0.02) }' || fail "ATE $ate m"
awk -v p="$precision" 'BEGIN { exit !(p > 70) }' || fail "mesh precision $precision %"

for pid in "${pids[@]}"; do kill -TERM "$pid" || fail "service $pid had already exited"; done
for pid in "${pids[@]}"; do
  for _ in $(seq 300); do kill -0 "$pid" 2> /dev/null || break; sleep 0.1; done
  kill -0 "$pid" 2> /dev/null && fail "service $pid still running 30 s after SIGTERM"
  code=0
  wait "$pid" || code=$?
  [ "$code" = 0 ] || fail "a service exited with $code after SIGTERM"
done
pids=()
echo "PASSED"
