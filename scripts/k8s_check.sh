#!/usr/bin/env bash
# Schema check of deploy/k8s/: every manifest document against the Kubernetes API schema of its kind
# (scripts/k8s_schema_check.mjs), beyond CI's structural check (tests/deploy/deploy_config_test.sh: valid
# YAML, the expected kinds, GPU limits, probe ports, selectors). No cluster is needed. First it feeds the
# validator a copy of the tracker manifest with a port written as a string and requires a rejection, so a
# validator that accepts everything fails the check.
#
#   bash scripts/k8s_check.sh     # needs node and npm (npm's registry once, for the pinned packages)
#
# Environment: HISLAM_K8S_CHECK_DIR (default out/k8s_check: the packages and the broken copy).
set -euo pipefail
cd "$(dirname "$0")/.."
dir=$(realpath -m "${HISLAM_K8S_CHECK_DIR:-out/k8s_check}")
mkdir -p "$dir"
if [ ! -d "$dir/node_modules/kubernetes-models" ] || [ ! -d "$dir/node_modules/js-yaml" ]; then
  (cd "$dir" && npm install --no-audit --no-fund --no-save --loglevel=error \
     kubernetes-models@5.1.0 js-yaml@4.1.0 > npm_install.log 2>&1) ||
    { tail -20 "$dir/npm_install.log"; exit 1; }
fi
# ES modules resolve packages from the script's own folder, so the validator runs from there.
cp scripts/k8s_schema_check.mjs "$dir/"
sed 's/containerPort: 50051/containerPort: "50051"/' deploy/k8s/tracker.yaml > "$dir/broken_tracker.yaml"
if node "$dir/k8s_schema_check.mjs" "$dir/broken_tracker.yaml" > "$dir/broken.log" 2>&1; then
  echo "the validator accepted a manifest with a string port" >&2; cat "$dir/broken.log" >&2; exit 1
fi
grep -q "containerPort must be integer" "$dir/broken.log" ||
  { echo "unexpected rejection of the broken copy:" >&2; cat "$dir/broken.log" >&2; exit 1; }
node "$dir/k8s_schema_check.mjs" deploy/k8s/*.yaml
