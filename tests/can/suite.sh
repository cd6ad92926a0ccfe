#!/bin/sh
# The SocketCAN test suite, as `make test` and `make test-can` run it: boots
# Debian's stock kernel under qemu with vcan0 (or, where this kernel has vcan and we
# are root, runs natively: scripts/canvm.sh --auto) and runs tests/can/vm.sh there
# (the canvm smoke test and tests/can/bench.sh). Without qemu (or the other packages
# canvm needs) it says what is missing and fails; it never skips.
#
# CAN_FULL=1 (make test-can) adds the whole table2-1 scenario over CAN (bench.sh
# --full), which takes about 7.5 minutes more under emulation.
#
# Ends with the suite's "N passed, N failed" line (repeated after canvm's own lines).
B=${HIL_BUILD:-build}
ROOT=$(cd "$(dirname "$0")/../.." && pwd)
cd "$ROOT" || exit 1
BIN=$B/canvm-bin
rm -rf "$BIN"
mkdir -p "$BIN" || exit 1
for p in hil plantd faultd iod ctrld logd; do
    if [ ! -x "$B/bin/$p" ]; then
        echo "not ok - $B/bin/$p missing (run make first)"
        echo "0 passed, 1 failed"
        exit 1
    fi
    cp "$B/bin/$p" "$BIN/"
done
out=$(mktemp "${TMPDIR:-/tmp}/cansuite.XXXXXX") || exit 1
trap 'rm -f "$out"' EXIT
# One vCPU: the lockstep bench is one process at a time anyway, and under TCG on a busy
# 2-core host it ran faster and steadier than with two (12 s against 16-21 s a run).
CANVM_QEMU_SMP=${CANVM_QEMU_SMP:-1}
export CANVM_QEMU_SMP
bash scripts/canvm.sh --timeout "${CANVM_TIMEOUT:-1200}" --bin "$BIN" \
    --file params:/hil/params --file scenarios:/hil/scenarios --file tests/can:/hil/tests/can \
    -- tests/can/vm.sh $([ "${CAN_FULL:-0}" = 1 ] && echo --full) 2>&1 | tee "$out"
rc=$(grep -a -o 'script exited with status [0-9]*' "$out" | tail -n 1 | grep -o '[0-9]*$')
last=$(tr -d '\r' <"$out" | grep -a -E '^[0-9]+ passed, [0-9]+ failed$' | tail -n 1)
if [ -z "$rc" ] || [ -z "$last" ]; then
    echo "not ok - the CAN suite did not run to its end (see the canvm lines above)"
    echo "0 passed, 1 failed"
    exit 1
fi
echo "$last"
[ "$rc" -eq 0 ]
