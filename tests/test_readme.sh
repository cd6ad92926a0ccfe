#!/bin/sh
# The README's quick start, run as the README writes it: the fenced block right under
# "## Quick start", one command a line, from the repository root. Two things differ,
# and only these:
#   - every path under runs/ goes to a temporary folder instead (the user's runs/ stays
#     as it was);
#   - `hil scope` is a server: it is started in the background with --listen
#     127.0.0.1:0 added (a free port: another scope may hold 8080), asked over HTTP
#     with curl, and stopped by its pid.
# A line passes when it exits 0 (within 5 minutes); the plots the README names must be
# there. About half a minute. Ends with "N passed, M failed".
set -u
cd "$(dirname "$0")/.." || exit 1

passed=0
failed=0
ok() { echo "ok - $1"; passed=$((passed + 1)); }
not_ok() {
    echo "not ok - $1"
    shift
    for l in "$@"; do printf '    %s\n' "$l"; done
    failed=$((failed + 1))
}
show() { sed -n '1,40s/^/    | /p' "$1"; }

T=$(mktemp -d "${TMPDIR:-/tmp}/test_readme.XXXXXX") || exit 1
scope_pid=""
stop_scope() {
    [ -n "$scope_pid" ] || return 0
    kill "$scope_pid" 2>/dev/null
    i=0
    while kill -0 "$scope_pid" 2>/dev/null && [ $i -lt 100 ]; do
        sleep 0.1
        i=$((i + 1))
    done
    if kill -0 "$scope_pid" 2>/dev/null; then
        kill -9 "$scope_pid" 2>/dev/null
        scope_stopped=0
    else
        scope_stopped=1
    fi
    wait "$scope_pid" 2>/dev/null
    scope_pid=""
}
trap 'stop_scope; rm -rf "$T"' EXIT
trap 'exit 130' INT TERM

# A user's shell, not make's: the block's `make` must not see make test's jobserver.
unset MAKEFLAGS MFLAGS MAKELEVEL MAKEOVERRIDES

awk '/^## Quick start[[:space:]]*$/ { q = 1; next }
     q && /^## / { exit }
     q && /^```/ { if (inb) exit; inb = 1; next }
     q && inb { print }' README.md >"$T/block"
n=$(grep -c . "$T/block")
if [ "$n" -ge 1 ] && [ "$n" -le 5 ]; then
    ok "README.md has a quick start of $n lines under '## Quick start' (at most 5)"
else
    not_ok "README.md has a quick start of 1 to 5 lines under '## Quick start'" \
        "found $n lines in the first fenced block after the heading"
    echo "$passed passed, $failed failed"
    exit 1
fi

# runs/... and a bare `runs` argument name the temporary folder instead.
to_tmp() {
    sed -e 's/[[:space:]][[:space:]]*#.*$//' \
        -e "s#\\([[:space:]=]\\)runs/#\\1$T/runs/#g" \
        -e "s#\\([[:space:]=]\\)runs\\([[:space:]]\\)#\\1$T/runs\\2#g" \
        -e "s#\\([[:space:]=]\\)runs\$#\\1$T/runs#"
}

scope_url=""
k=0
while IFS= read -r line; do
    k=$((k + 1))
    cmd=$(printf '%s\n' "$line" | to_tmp)
    [ -n "$cmd" ] || continue
    line=$(printf '%s\n' "$line" | sed 's/[[:space:]][[:space:]]*#.*$//')
    out="$T/line$k.out"
    case "$cmd" in
    "hil scope"* | */hil\ scope*)
        # In the background; its first lines give the URL.
        eval "exec $cmd --listen 127.0.0.1:0" >"$out" 2>&1 </dev/null &
        scope_pid=$!
        i=0
        while [ $i -lt 100 ]; do
            scope_url=$(sed -n 's/.*live page \(http:[^ ]*\).*/\1/p' "$out" | head -n 1)
            [ -n "$scope_url" ] && break
            kill -0 "$scope_pid" 2>/dev/null || break
            sleep 0.1
            i=$((i + 1))
        done
        if [ -n "$scope_url" ]; then
            ok "line $k: $line (listening: $scope_url)"
        else
            not_ok "line $k: $line" "no URL within 10 s (ran: $cmd --listen 127.0.0.1:0)"
            show "$out"
        fi
        ;;
    *)
        timeout 300 sh -c "$cmd" >"$out" 2>&1 </dev/null
        rc=$?
        if [ $rc -eq 0 ]; then
            ok "line $k: $line"
        else
            not_ok "line $k: $line" "exit status $rc (ran: $cmd)"
            show "$out"
        fi
        ;;
    esac
done <"$T/block"

# The plots the README names, in the run directory the block wrote.
if grep -q 'runs/default' "$T/block"; then
    missing=""
    for f in position.png following_error.png command.png summary.json run.lcm; do
        [ -s "$T/runs/default/$f" ] || missing="$missing $f"
    done
    if [ -z "$missing" ]; then
        ok "runs/default holds position.png, following_error.png, command.png, summary.json, run.lcm"
    else
        not_ok "runs/default holds the files the README names" "missing:$missing"
    fi
fi

# The scope answers over HTTP: the live page, the runs page, and its listing of the run.
if [ -n "$scope_url" ]; then
    base=${scope_url%%\?*}
    base=${base%/}
    token=${scope_url#*token=}
    live=$(curl -s -m 10 -o "$T/live.html" -w '%{http_code}' "$scope_url")
    runs=$(curl -s -m 10 -o /dev/null -w '%{http_code}' "$base/runs?token=$token")
    curl -s -m 10 -o "$T/runs.json" "$base/api/runs"
    if [ "$live" = 200 ] && grep -qi '<html' "$T/live.html" && [ "$runs" = 200 ]; then
        ok "hil scope serves the live page and the runs page (HTTP $live, $runs)"
    else
        not_ok "hil scope serves the live page and the runs page" "HTTP $live and $runs"
    fi
    if grep -q '"path":"default"' "$T/runs.json"; then
        ok "hil scope's runs page lists the run directory default"
    else
        not_ok "hil scope's runs page lists the run directory default" \
            "$(head -c 300 "$T/runs.json")"
    fi
fi
if [ -n "$scope_pid" ]; then
    stop_scope
    if [ "$scope_stopped" = 1 ]; then
        ok "hil scope ends on SIGTERM"
    else
        not_ok "hil scope ends on SIGTERM" "still running after 10 s: killed"
    fi
fi

echo "$passed passed, $failed failed"
[ "$failed" -eq 0 ]
