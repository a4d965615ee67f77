#!/usr/bin/env bash
# The test command: installs what is missing, builds, and runs every test with ctest.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install_deps.sh
bash scripts/build.sh
build_dir=${HISLAM_BUILD_DIR:-build}
ctest --test-dir "$build_dir" --output-on-failure --parallel "${HISLAM_JOBS:-$(nproc)}"
