#!/bin/sh
# Smoke test for scripts/canvm.sh: vcan0 exists, a frame sent with cansend
# reaches a candump started before it, and vcan0 can be taken down and up.
# Runs under busybox sh in the VM or natively (as root, vcan0 created by
# canvm.sh):  scripts/canvm.sh -- tests/can/smoke.sh
IF=${1:-vcan0}
TMPD=$(mktemp -d "${TMPDIR:-/tmp}/cansmoke.XXXXXX") || exit 1
trap 'rm -rf "$TMPD"' EXIT
pass=0
fail=0

ok() {
    echo "ok - $1"
    pass=$((pass + 1))
}
notok() {
    echo "not ok - $1"
    shift
    for l in "$@"; do echo "#   $l"; done
    fail=$((fail + 1))
}

# A candump started first, then frames sent until it has seen one (or 5 s):
# no race with candump's bind. Prints candump's output.
dump_one() { # IF ID#DATA
    out=$TMPD/dump.$$
    : >"$out"
    candump -n 1 -T 5000 "$1" >"$out" 2>&1 &
    dpid=$!
    i=0
    while [ $i -lt 50 ] && [ ! -s "$out" ]; do
        cansend "$1" "$2" 2>>"$TMPD/send.err"
        sleep 0.1
        i=$((i + 1))
    done
    wait $dpid
    cat "$out"
}

# 1. The tools are there.
missing=""
for t in ip candump cansend cangen cansequence; do
    command -v $t >/dev/null 2>&1 || missing="$missing $t"
done
if [ -z "$missing" ]; then ok "can-utils and ip present"; else notok "can-utils and ip present" "missing:$missing"; fi

# 2. vcan0 is there and up.
link=$(ip -details link show dev "$IF" 2>&1)
case "$link" in
*"<"*UP*">"*vcan*) ok "$IF exists, is vcan and up" ;;
*) notok "$IF exists, is vcan and up" "$link" ;;
esac

# 3. cansend -> candump.
got=$(dump_one "$IF" 123#DEADBEEF)
case "$got" in
*"123"*"[4]"*"DE AD BE EF"*) ok "cansend $IF 123#DEADBEEF received by candump" ;;
*) notok "cansend $IF 123#DEADBEEF received by candump" "candump printed: $got" "cansend errors: $(cat "$TMPD/send.err" 2>/dev/null)" ;;
esac

# 4. Down: the link says so and sending fails.
if ip link set "$IF" down 2>"$TMPD/err"; then
    st=$(ip link show dev "$IF")
    if cansend "$IF" 321#01 2>/dev/null; then sent=yes; else sent=no; fi
    case "$st" in
    *"<"*UP*">"*) notok "ip link set $IF down" "still UP: $st" ;;
    *) if [ $sent = no ]; then ok "ip link set $IF down (cansend then fails)"; else notok "ip link set $IF down" "cansend still succeeded"; fi ;;
    esac
else
    notok "ip link set $IF down" "$(cat "$TMPD/err")"
fi

# 5. Up again: frames flow again.
if ip link set "$IF" up 2>"$TMPD/err"; then
    : >"$TMPD/send.err"
    got=$(dump_one "$IF" 1A5#C0FFEE)
    case "$got" in
    *"1A5"*"[3]"*"C0 FF EE"*) ok "ip link set $IF up (frames flow again)" ;;
    *) notok "ip link set $IF up (frames flow again)" "candump printed: $got" "cansend errors: $(cat "$TMPD/send.err" 2>/dev/null)" ;;
    esac
else
    notok "ip link set $IF up" "$(cat "$TMPD/err")"
fi

echo "$pass passed, $fail failed"
[ "$fail" -eq 0 ]
