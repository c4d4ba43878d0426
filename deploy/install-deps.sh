#!/usr/bin/env bash
# Installs the Debian 12 packages that handscan's build, tests and demo need.
# Idempotent: when every package is present it only checks (well under a second).
# Works as root or through sudo. HANDSCAN_SKIP_DEPS=1 skips it entirely.
# --tsan also installs clang and its ThreadSanitizer runtime (make tsan); --asan clang and its
# AddressSanitizer/UBSan runtimes (make asan); --fuzz those and libFuzzer (make fuzz); --bench
# the references the analysis benchmark compares with (make bench): Open3D's Python module and
# CGAL's headers; --soak rt-tests, whose cyclictest the soak runs as a probe of the machine
# (make soak).
set -euo pipefail

PACKAGES=(
  build-essential cmake ninja-build pkg-config git
  libeigen3-dev libopencv-dev libembree-dev libtbb-dev
  libopenvdb-dev libboost-dev            # OpenVDB's headers need Boost's
  libyaml-cpp-dev libcli11-dev nlohmann-json3-dev libspdlog-dev libfmt-dev
  libgtest-dev libgmock-dev libbenchmark-dev
  libreaderwriterqueue-dev libconcurrentqueue-dev  # lock-free rings
  libaravis-dev libusb-1.0-0-dev aravis-tools-cli  # GigE Vision (aravis-0.8.pc needs libusb's)
  aravis-tools                                     # arv-fake-gv-camera-0.8 for the GigE tests
  libgpiod-dev                                     # GPIO trigger lines (libgpiod 1.6)
  libopencv-contrib-dev libceres-dev               # calibration: ChArUco (aruco), bundle adjustment
  liblz4-dev                                       # the session store's lz4 codec
  python3-numpy python3-lz4 python3-pil            # clients/python: session reader and its tests
  python3-yaml                                     # tests/tools/check_pose_params.py (hand.yaml)
  python3-matplotlib                               # clients/python: handscan.analysis_report figures
  iproute2 procps                                  # loopback camera addresses and sysctls in tests
  libgrpc++-dev libprotobuf-dev protobuf-compiler protobuf-compiler-grpc  # the gRPC service
  libabsl-dev                                      # Abseil's thread-safety annotations (core/mutex.h)
  python3-grpcio python3-protobuf                  # clients/python: the gRPC client
  libsystemd-dev systemd                           # sd_notify/watchdog; systemd-analyze verify
  libcpp-httplib-dev                               # the Prometheus metrics page and the web page
  libjs-chart.js libjs-three                       # the web page's charts and 3-D view (compiled in)
  chromium chromium-driver python3-selenium        # the web page's test in a real browser
  openssl                                          # deploy/make-credentials.sh (CA, certificates)
  tmux                                             # handscanctl monitor's screen test
  prometheus                                       # promtool check metrics on the served page
)

for arg in "$@"; do
  case "$arg" in
    --tsan | --asan) PACKAGES+=(clang libclang-rt-14-dev) ;;
    --fuzz) PACKAGES+=(clang libclang-rt-14-dev libfuzzer-14-dev) ;;
    --bench) PACKAGES+=(python3-open3d libcgal-dev) ;;
    --soak) PACKAGES+=(rt-tests) ;;
    *)
      echo "install-deps: unknown option '$arg' (known: --tsan, --asan, --fuzz, --bench, --soak)" >&2
      exit 2
      ;;
  esac
done

if [[ "${HANDSCAN_SKIP_DEPS:-0}" == 1 ]]; then exit 0; fi

missing=()
for p in "${PACKAGES[@]}"; do
  status=$(dpkg-query -W -f='${db:Status-Status}' "$p" 2>/dev/null || true)
  [[ "$status" == installed ]] || missing+=("$p")
done
if [[ ${#missing[@]} -eq 0 ]]; then
  exit 0
fi

echo "install-deps: installing ${missing[*]}"
if [[ $(id -u) -eq 0 ]]; then
  SUDO=()
elif command -v sudo >/dev/null 2>&1; then
  SUDO=(sudo)
else
  echo "install-deps: need root or sudo to install: ${missing[*]}" >&2
  exit 1
fi
export DEBIAN_FRONTEND=noninteractive
"${SUDO[@]}" apt-get update -qq
"${SUDO[@]}" apt-get install -y -qq --no-install-recommends "${missing[@]}"
