#!/bin/sh
# Runs each fuzz target of a `make fuzz` build for a set time (or FUZZ_RUNS inputs), one
# after the other at low priority (the machine is shared), and reports executions and
# crashes per target in BUILD/report.txt.
#
#   sh tests/fuzz/run.sh BUILD SECONDS NAME...
#
# Each target starts from its kept corpus, tests/fuzz/corpus/NAME (read only here), and
# writes what it finds into BUILD/work/NAME; a crash, leak, timeout (FUZZ_TIMEOUT, 10 s) or
# out-of-memory input goes to tests/fuzz/crashes/NAME/ (keep it: test_fuzz replays it
# once fixed). tests/fuzz/minimise.sh merges the work corpus back, minimised.
set -u
build=$1
secs=$2
shift 2
report=$build/report.txt
mkdir -p "$build/work"
: > "$report"
printf '%-12s %12s %8s %9s %s\n' target executions crashes seconds corpus >> "$report"
status=0
for t in "$@"; do
    bin=$build/bin/fuzz_$t
    mkdir -p "$build/work/$t" "tests/fuzz/crashes/$t" "tests/fuzz/corpus/$t"
    before=$(ls "tests/fuzz/crashes/$t" | wc -l)
    if [ -n "${FUZZ_RUNS:-}" ]; then limit="-runs=$FUZZ_RUNS"; else limit="-max_total_time=$secs"; fi
    log=$build/work/$t.log
    echo "== fuzz_$t ($limit)"
    start=$(date +%s)
    # -max_len 65536: the seeds include whole small run logs
    ASAN_OPTIONS=detect_leaks=1 nice -n "${FUZZ_NICE:-15}" "$bin" $limit -timeout="${FUZZ_TIMEOUT:-10}" \
        -rss_limit_mb=2048 -max_len=65536 -print_final_stats=1 \
        -artifact_prefix="tests/fuzz/crashes/$t/" "$build/work/$t" "tests/fuzz/corpus/$t" \
        > "$log" 2>&1
    rc=$?
    # fuzz_seghdr's segment file, when a crash or timeout ended it before its unlink
    find /dev/shm -maxdepth 1 -name 'hil.fuzz-*.ring' -user "$(id -u)" -delete 2>/dev/null
    secs_used=$(($(date +%s) - start))
    execs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$log" | tail -n 1)
    after=$(ls "tests/fuzz/crashes/$t" | wc -l)
    found=$((after - before))
    files=$(ls "$build/work/$t" | wc -l)
    printf '%-12s %12s %8d %9d %s\n' "$t" "${execs:-?}" "$found" "$secs_used" "$files" >> "$report"
    tail -n 4 "$log"
    if [ "$rc" -ne 0 ] || [ "$found" -ne 0 ]; then
        status=1
        echo "fuzz_$t: exit $rc, $found new input(s) in tests/fuzz/crashes/$t/ (log: $log)"
    fi
done
echo
cat "$report"
exit $status
