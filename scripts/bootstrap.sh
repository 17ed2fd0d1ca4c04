#!/usr/bin/env bash
# Installs every Debian package vorloop needs (idempotent) and builds into build/ (or $VL_BUILD_DIR).
# Usage: scripts/bootstrap.sh [extra cmake -D options...]
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
build=${VL_BUILD_DIR:-$here/build}

packages=(
  build-essential cmake git pkg-config
  libfastrtps-dev libfastcdr-dev fastddsgen fastdds-tools   # Fast DDS 2.9 + IDL generator
  libssl-dev zlib1g-dev libzstd-dev liblz4-dev libsimbody-dev liburdfdom-dev libeigen3-dev libyaml-cpp-dev nlohmann-json3-dev
  libgtest-dev libgmock-dev libbenchmark-dev
  python3 python3-matplotlib python3-numpy                 # the plotting tool (tools/plot_run.py)
  default-jre-headless                                     # fastddsgen runs on Java
  iproute2                                                 # network namespaces for DDS tests
  openssh-server openssh-client                            # the ssh launcher and its test's sshd
  cyclonedds-dev cyclonedds-tools                          # Cyclone DDS + idlc: the interop test's observer
  nodejs                                                   # foreign readers of recordings (tests/e2e/js)
  clang                                                    # libFuzzer targets (scripts/fuzz.sh)
)
missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  echo "bootstrap: installing ${missing[*]}"
  sudo_cmd=""
  [ "$(id -u)" -ne 0 ] && sudo_cmd="sudo"
  $sudo_cmd apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $sudo_cmd apt-get install -y -qq --no-install-recommends "${missing[@]}"
else
  echo "bootstrap: all Debian packages present"
fi
# npm: Debian's package on a plain Debian 12; a Node.js from elsewhere (e.g. NodeSource) bundles
# its own npm and conflicts with Debian's, so it is installed only when no npm is there.
if ! command -v npm >/dev/null 2>&1; then
  echo "bootstrap: installing npm"
  sudo_cmd=""
  [ "$(id -u)" -ne 0 ] && sudo_cmd="sudo"
  DEBIAN_FRONTEND=noninteractive $sudo_cmd apt-get install -y -qq --no-install-recommends npm
fi

cmake -S "$here" -B "$build" -DCMAKE_BUILD_TYPE=Release "$@"
cmake --build "$build" -j"$(nproc)"
echo "bootstrap: built into $build (executables in $build/bin)"
