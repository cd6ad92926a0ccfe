#!/bin/sh
# Runs each test given on the command line (an executable or a .sh script),
# shows its output, and ends with one line counting the tests that failed.
# A test passes when it exits 0 and its closing line reports 0 failed.
set -u
failed=0
passed=0
names=""
for t in "$@"; do
    echo "=== $t"
    start=$(date +%s)
    out=$(mktemp)
    case "$t" in
    *.sh) sh "$t" >"$out" 2>&1 ;;
    *) "$t" >"$out" 2>&1 ;;
    esac
    rc=$?
    cat "$out"
    last=$(grep -E '^[0-9]+ passed, [0-9]+ failed$' "$out" | tail -n 1)
    rm -f "$out"
    secs=$(($(date +%s) - start))
    case "$last" in
    *" 0 failed") ok=1 ;;
    *) ok=0 ;;
    esac
    if [ "$rc" -eq 0 ] && [ "$ok" -eq 1 ]; then
        passed=$((passed + 1))
        echo "=== PASS $t (${secs}s)"
    else
        failed=$((failed + 1))
        names="$names $t"
        echo "=== FAIL $t (exit $rc${last:+, $last}) (${secs}s)"
    fi
done
echo
echo "test programs: $passed passed, $failed failed${names:+ ($names )}"
[ "$failed" -eq 0 ]
