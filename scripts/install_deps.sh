#!/usr/bin/env bash
# Installs the Debian 12 packages the project builds with. Idempotent: packages already installed are
# skipped, and nothing is downloaded when everything is present. Needs root (or sudo) only when something
# is missing.
set -euo pipefail

packages=(
  build-essential cmake ninja-build ccache pkg-config git
  libeigen3-dev libabsl-dev
  libprotobuf-dev protobuf-compiler libgrpc++-dev protobuf-compiler-grpc
  libtorch-dev
  # OpenBLAS for libtorch's CPU matrix products (Debian's default libblas is the slow reference BLAS).
  libopenblas0-openmp
  libopencv-dev
  libpng-dev libturbojpeg0-dev
  libyaml-cpp-dev libcli11-dev libnanoflann-dev nlohmann-json3-dev
  libgtest-dev libgmock-dev
  python3 python3-numpy python3-scipy python3-yaml
  # The independent Python client (clients/python) and its test (tests/services): gRPC for Python, and
  # openssl for the test's TLS certificate.
  python3-grpcio python3-protobuf openssl
  # deploy/docker-compose*.yml are checked with `docker-compose config` (tests/deploy).
  docker-compose
)

missing=()
for package in "${packages[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$package" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$package")
  fi
done

if [ ${#missing[@]} -eq 0 ]; then
  echo "install_deps: all ${#packages[@]} packages present"
  exit 0
fi

echo "install_deps: installing ${missing[*]}"
sudo_cmd=()
if [ "$(id -u)" -ne 0 ]; then sudo_cmd=(sudo); fi
export DEBIAN_FRONTEND=noninteractive
"${sudo_cmd[@]}" apt-get update -q
"${sudo_cmd[@]}" apt-get install -y -q --no-install-recommends "${missing[@]}"
