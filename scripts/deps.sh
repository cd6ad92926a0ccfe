#!/bin/sh
# Checks the Debian packages hilbench needs (docs/building.md, "Packages") and installs
# the missing ones when run as root; otherwise prints the exact apt-get line and
# fails. `make`, `make test` and `make run` call it, so a fresh Debian machine
# needs nothing but the two commands in the README.
#
#   scripts/deps.sh          check/install everything (build, run and tests)
#   scripts/deps.sh --list   print the package list and exit
set -eu

# What each is for:
#   gcc make                 the build
#   liblcm-dev liblcm-bin    LCM messages (lcm-gen -c), event logs, lcm-logplayer
#   libinih-dev              INI parsing of params and scenarios
#   libgsl-dev               fitting (hil doctor) and the integrator baseline
#   libjansson-dev           JSON (doctor.json; hil campaign: plan, results, campaign.json)
#   gnuplot-nox              PNG plots
#   libjansson-dev           JSON (summary.json, sweep.json, replay.json; the tests
#                            read them back with it)
#   libxxhash-dev            the checksum of checkpoints (XXH3, header-only)
#   can-utils iproute2       candump/cansend/cangen and `ip link` for CAN tests
#   qemu-system-x86 busybox-static cpio
#                            booting Debian's stock kernel (which has vcan) for
#                            the SocketCAN tests on kernels built without CAN
#   slurm-wlm munge          hil campaign --slurm, and the one-node cluster its
#                            test starts (tests/slurm/cluster.sh)
#   libwebsockets-dev        hil scope's HTTP and WebSocket server
#   libssl-dev               HMAC-SHA256 (libcrypto) of the messages that cross LCM
#   chromium                 the headless browser of the scope test
#   curl                     the README's quick start test asks the scope over HTTP
#   linuxcnc-uspace linuxcnc-uspace-dev
#                            LinuxCNC as the controller under test ([controller] kind =
#                            linuxcnc) and the headers and Makefile.modinc its HAL
#                            component (linuxcnc/hilbench.c) is built with
# and npm (uPlot and playwright-core, package.json): any npm will do, so only when
# there is no npm command at all are Debian's nodejs and npm added to the list.
PKGS="gcc make liblcm-dev liblcm-bin libinih-dev libgsl-dev libjansson-dev gnuplot-nox can-utils \
libxxhash-dev iproute2 qemu-system-x86 busybox-static cpio slurm-wlm munge libwebsockets-dev libssl-dev chromium curl \
linuxcnc-uspace linuxcnc-uspace-dev"
# LinuxCNC refuses to run as root: a root hil run runs a LinuxCNC bench as this user.
BENCH_USER=hilbench

if [ "${1:-}" = "--list" ]; then
    echo $PKGS
    exit 0
fi

if ! command -v dpkg-query >/dev/null 2>&1; then
    echo "deps.sh: this is not a Debian system (no dpkg-query); install the equivalents of:" >&2
    echo "  $PKGS" >&2
    exit 1
fi

missing=""
for p in $PKGS; do
    st=$(dpkg-query -W -f='${Status}' "$p" 2>/dev/null || true)
    case "$st" in
    *" installed") ;;
    *) missing="$missing $p" ;;
    esac
done

if ! command -v npm >/dev/null 2>&1; then
    missing="$missing nodejs npm"
fi

# The bench user matters only to root: an ordinary user runs LinuxCNC as itself.
need_user=0
if [ "$(id -u)" -eq 0 ] && ! id -u "$BENCH_USER" >/dev/null 2>&1; then
    need_user=1
fi

[ -z "$missing" ] && [ "$need_user" -eq 0 ] && exit 0

if [ "$(id -u)" -ne 0 ]; then
    echo "deps.sh: missing Debian packages:$missing" >&2
    echo "deps.sh: install them with:" >&2
    echo "  sudo apt-get install -y --no-install-recommends$missing" >&2
    exit 1
fi

if [ -n "$missing" ]; then
    echo "deps.sh: installing missing Debian packages:$missing" >&2
    export DEBIAN_FRONTEND=noninteractive
    apt-get update -q >&2
    # shellcheck disable=SC2086
    apt-get install -y -q --no-install-recommends $missing >&2
fi
if [ "$need_user" -eq 1 ]; then
    echo "deps.sh: creating user $BENCH_USER (LinuxCNC benches run as it when hil runs as root)" >&2
    useradd --create-home --shell /usr/sbin/nologin --comment "hilbench: LinuxCNC benches" \
        "$BENCH_USER" >&2
fi
