#!/bin/sh
# The SocketCAN suite where vcan0 exists (in the canvm VM, or natively): the canvm
# smoke test, then the bench over CAN (tests/can/bench.sh). Prints both scripts' lines
# and one closing "N passed, N failed" for all. Started by tests/can/suite.sh; its
# arguments (--full) go to bench.sh.
D="${HIL_ROOT:-}/hil/tests/can"
pass=0
fail=0
for t in smoke.sh bench.sh; do
    echo "## $t"
    out=$(mktemp) || exit 1
    # Streamed as it runs: a suite that runs out of time still shows how far it got.
    # shellcheck disable=SC2068
    { if [ "$t" = bench.sh ]; then sh "$D/$t" $@ 2>&1; else sh "$D/$t" 2>&1; fi; echo $? >"$out.rc"; } | tee "$out"
    rc=$(cat "$out.rc" 2>/dev/null || echo 1)
    rm -f "$out.rc"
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
