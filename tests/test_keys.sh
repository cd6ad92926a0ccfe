#!/bin/sh
# docs/keys.md against the key table it is generated from (build/bin/keys, the table
# hil run checks scenarios with), and against `hil run --keys`: a key added, changed or
# documented in the table and not in docs/keys.md fails, with the difference; `make
# keys` writes it again.
set -u
cd "$(dirname "$0")/.." || exit 1
bin=${HIL_BUILD:-build}/bin/keys
out=$(mktemp)
trap 'rm -f "$out"' EXIT
pass=0
fail=0
if ! "$bin" >"$out"; then
    echo "not ok - $bin runs"
    echo "0 passed, 1 failed"
    exit 1
fi
if [ "$(grep -c '^| `' "$out")" -ge 50 ]; then
    pass=$((pass + 1)); echo "ok - $bin lists the keys ($(grep -c '^| `' "$out") rows)"
else
    fail=$((fail + 1)); echo "not ok - $bin lists the keys"; echo "    $(grep -c '^| `' "$out") rows"
fi
if diff -u docs/keys.md "$out" >/dev/null; then
    pass=$((pass + 1)); echo "ok - docs/keys.md is the key table's (make keys)"
else
    fail=$((fail + 1)); echo "not ok - docs/keys.md is the key table's (make keys)"
    diff -u docs/keys.md "$out" | head -40 | sed 's/^/    /'
fi
hil=${HIL_BUILD:-build}/bin/hil
if "$hil" run --keys | diff -u docs/keys.md - >/dev/null; then
    pass=$((pass + 1)); echo "ok - hil run --keys prints docs/keys.md"
else
    fail=$((fail + 1)); echo "not ok - hil run --keys prints docs/keys.md"
    "$hil" run --keys | diff -u docs/keys.md - | head -20 | sed 's/^/    /'
fi
echo "$pass passed, $fail failed"
[ "$fail" -eq 0 ]
