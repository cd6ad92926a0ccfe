#!/bin/sh
# docs/keys.md against `hil run --keys`, which prints the key table hil run checks
# scenarios with: a key added, changed or documented in the table and not in
# docs/keys.md fails, with the difference; `make keys` writes it again.
set -u
cd "$(dirname "$0")/.." || exit 1
hil=${HIL_BUILD:-build}/bin/hil
out=$(mktemp)
trap 'rm -f "$out"' EXIT
pass=0
fail=0
if ! "$hil" run --keys >"$out"; then
    echo "not ok - $hil run --keys runs"
    echo "0 passed, 1 failed"
    exit 1
fi
if [ "$(grep -c '^| `' "$out")" -ge 50 ]; then
    pass=$((pass + 1)); echo "ok - hil run --keys lists the keys ($(grep -c '^| `' "$out") rows)"
else
    fail=$((fail + 1)); echo "not ok - hil run --keys lists the keys"; echo "    $(grep -c '^| `' "$out") rows"
fi
if diff -u docs/keys.md "$out" >/dev/null; then
    pass=$((pass + 1)); echo "ok - docs/keys.md is what hil run --keys prints (make keys)"
else
    fail=$((fail + 1)); echo "not ok - docs/keys.md is what hil run --keys prints (make keys)"
    diff -u docs/keys.md "$out" | head -40 | sed 's/^/    /'
fi
echo "$pass passed, $fail failed"
[ "$fail" -eq 0 ]
