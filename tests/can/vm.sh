#!/bin/sh
# The SocketCAN suite where vcan0 exists (in the canvm VM, or natively): the canvm
# smoke test, then the bench over CAN (tests/can/bench.sh). Prints both scripts' lines
# and one closing "N passed, N failed" for all. Started by tests/can/suite.sh.
D="${HIL_ROOT:-}/hil/tests/can"
pass=0
fail=0
for t in smoke.sh bench.sh; do
    echo "## $t"
    out=$(mktemp) || exit 1
    sh "$D/$t" >"$out" 2>&1
    rc=$?
    cat "$out"
    last=$(grep -E '^[0-9]+ passed, [0-9]+ failed$' "$out" | tail -n 1)
    rm -f "$out"
    if [ -z "$last" ]; then
        echo "not ok - $t ended without its closing line (exit $rc)"
        fail=$((fail + 1))
        continue
    fi
    p=${last%% passed*}
    f=${last#*passed, }
    f=${f%% failed}
    pass=$((pass + p))
    fail=$((fail + f))
    if [ "$rc" -ne 0 ] && [ "$f" -eq 0 ]; then
        echo "not ok - $t exited $rc"
        fail=$((fail + 1))
    fi
done
echo "$pass passed, $fail failed"
[ "$fail" -eq 0 ]
