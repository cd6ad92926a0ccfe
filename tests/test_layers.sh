#!/bin/sh
# The layering of scripts/layers.txt against every #include "DIR/..." of the tracked
# .c and .h files: an include of a folder the table does not allow fails, naming the
# file and line, and so does a folder of code the table does not list. One case per
# folder; the table's own parse is a case too.
set -u
cd "$(dirname "$0")/.." || exit 1
table=scripts/layers.txt
pass=0
fail=0
ok() { pass=$((pass + 1)); echo "ok - $1"; }
bad() { fail=$((fail + 1)); echo "not ok - $1"; printf '%s\n' "$2" | sed 's/^/    /'; }

folders=$(git ls-files '*.c' '*.h' | grep / | cut -d/ -f1 | sort -u)
if [ -z "$folders" ]; then
    echo "not ok - the tracked files: git ls-files lists none (not a git checkout?)"
    echo "0 passed, 1 failed"
    exit 1
fi
listed=$(sed 's/#.*//' "$table" | awk -F: 'NF > 1 { gsub(/ /, "", $1); print $1 }' | sort -u)
missing=$(printf '%s\n' "$folders" | grep -vxF "$listed")
if [ -n "$listed" ] && [ -z "$missing" ]; then
    ok "every folder of code is in $table ($(printf '%s\n' "$folders" | wc -l) folders)"
else
    bad "every folder of code is in $table" "not listed: ${missing:-(the table lists nothing)}"
fi

for d in $folders; do
    allowed=$(sed 's/#.*//' "$table" | awk -F: -v d="$d" '{ f = $1; gsub(/ /, "", f) } f == d { print $2 }')
    files=$(git ls-files "$d/*.c" "$d/*.h")
    [ -n "$files" ] || continue
    # file:line:DIR of every include of another folder
    found=$(printf '%s\n' $files | xargs grep -Hn '^[[:space:]]*#[[:space:]]*include[[:space:]]*"[a-z_]*/' |
        sed -E 's/^([^:]*):([0-9]*):[[:space:]]*#[[:space:]]*include[[:space:]]*"([a-z_]*)\/.*/\1:\2:\3/' |
        awk -F: -v d="$d" '$3 != d')
    n=$(printf '%s' "$found" | grep -c . || true)
    wrong=""
    case " $allowed " in
    *" * "*) ;;
    *)
        wrong=$(printf '%s\n' "$found" | while IFS=: read -r f l inc; do
            [ -n "$inc" ] || continue
            case " $allowed " in *" $inc "*) ;; *) echo "$f:$l includes $inc/ ($d may include:$allowed)" ;; esac
        done)
        ;;
    esac
    if [ -z "$wrong" ]; then
        ok "$d includes only what $table allows ($n includes of other folders)"
    else
        bad "$d includes only what $table allows" "$wrong"
    fi
done
echo "$pass passed, $fail failed"
[ "$fail" -eq 0 ]
