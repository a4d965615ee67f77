#!/usr/bin/env bash
# usage: deploy_config_test.sh REPO_ROOT
# The deployment files are valid: both Compose files pass `docker-compose config` (Debian's docker-compose),
# the Kubernetes manifests are YAML with the expected kinds, GPU limits and gRPC probes, and
# scripts/docker_check.sh parses.
set -euo pipefail
root=$1
export HISLAM_TOKEN=ci-check
for file in docker-compose.yml docker-compose.cpu.yml; do
  docker-compose -f "$root/deploy/$file" config -q
  services=$(docker-compose -f "$root/deploy/$file" config --services | sort | tr '\n' ' ')
  [ "$services" = "backend mapper tracker " ] || { echo "$file: services '$services'" >&2; exit 1; }
done
# Whole outputs first: `grep -q` leaving a pipe early would fail the pipeline (pipefail, SIGPIPE).
gpu_config=$(docker-compose -f "$root/deploy/docker-compose.yml" config)
cpu_config=$(docker-compose -f "$root/deploy/docker-compose.cpu.yml" config)
grep -q 'driver: nvidia' <<< "$gpu_config"
if grep -q 'nvidia' <<< "$cpu_config"; then
  echo "the CPU variant reserves GPUs" >&2; exit 1
fi
# The image check (scripts/docker_check.sh needs a Docker engine, which CI lacks) at least parses.
bash -n "$root/scripts/docker_check.sh"
bash -n "$root/scripts/k8s_check.sh"
if command -v node > /dev/null; then node --check "$root/scripts/k8s_schema_check.mjs"; fi
python3 - "$root/deploy/k8s" <<'PY'
import glob, os, sys
import yaml
folder = sys.argv[1]
kinds = {}
for path in sorted(glob.glob(os.path.join(folder, "*.yaml"))):
    for doc in yaml.safe_load_all(open(path)):
        if not doc:
            continue
        kinds.setdefault(doc["kind"], []).append(doc["metadata"]["name"])
        if doc["kind"] == "Deployment":
            container = doc["spec"]["template"]["spec"]["containers"][0]
            assert container["resources"]["limits"]["nvidia.com/gpu"] == 1, path
            port = container["ports"][0]["containerPort"]
            for probe in ("readinessProbe", "livenessProbe"):
                assert container[probe]["grpc"]["port"] == port, (path, probe)
            assert doc["spec"]["selector"]["matchLabels"] == doc["spec"]["template"]["metadata"]["labels"], path
assert sorted(kinds.get("Deployment", [])) == ["hislam-backend", "hislam-mapper", "hislam-tracker"], kinds
assert sorted(kinds.get("Service", [])) == ["hislam-backend", "hislam-mapper", "hislam-tracker"], kinds
assert "Secret" in kinds, kinds
print("k8s:", kinds)
PY
