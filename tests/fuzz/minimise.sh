#!/bin/sh
# Merges what `make fuzz` found (build/fuzz/work/NAME) into the kept corpus
# (tests/fuzz/corpus/NAME), minimised with libFuzzer's -set_cover_merge=1 (a greedy
# smallest set of inputs with the same coverage), so the corpus stays small.
#
#   sh tests/fuzz/minimise.sh [BUILD] NAME...
set -eu
build=build/fuzz
[ -d "${1:-}" ] && { build=$1; shift; }
for t in "$@"; do
    new=$(mktemp -d)
    nice -n "${FUZZ_NICE:-15}" "$build/bin/fuzz_$t" -set_cover_merge=1 -max_len=65536 -timeout=10 \
        "$new" "tests/fuzz/corpus/$t" "$build/work/$t" > "$build/work/$t.merge.log" 2>&1
    rm -rf "tests/fuzz/corpus/$t"
    mkdir -p "tests/fuzz/corpus/$t"
    cp "$new"/* "tests/fuzz/corpus/$t/" 2>/dev/null || true
    rm -rf "$new"
    echo "$t: $(ls "tests/fuzz/corpus/$t" | wc -l) inputs, $(du -sk "tests/fuzz/corpus/$t" | cut -f1) kB"
done
