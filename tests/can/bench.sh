#!/bin/sh
# The whole bench over SocketCAN, on vcan0 of a real kernel: in the canvm VM
# (Debian's stock kernel under qemu) or natively where vcan exists. Run by
# tests/can/suite.sh through scripts/canvm.sh; needs hil and the daemons on PATH,
# scenarios/ and params/ under "$HIL_ROOT/hil", and can-utils.
#
#   1. shmwire reference runs in this kernel: the 16-bit ADC, and an ADC that quantises
#      exactly as the bus does (11 bits over +-10.24 V: LSB 0.01 V = 1 per mille)
#   2. CAN in lockstep equals the second one frame for frame, and the first within the
#      documented effect of the torque quantisation; candump sees the documented ids,
#      lengths and order, one SYNC per servo cycle; the SYNC -> TPDO1 time is measured
#   3. cansend NMT stop disables the drive (event; no force in the plant), NMT start
#      enables it again; a feedback fault gives an EMCY and, when it is over, its reset
#   4. one run disturbed in every way at once: cangen floods and malformed frames
#      (counted exactly), ip link set down / up (events on both ends), iod and ctrld
#      killed late in the run, every 499th frame of the cyclic exchange lost (HIL_CAN_DROP):
#      the run is the undisturbed run, frame for frame
#   5. realtime mode (100 Hz frames): SYNCs answered, the reply timed (reported)
#   6. with --full (make test-can): the whole table2-1 scenario (7.5 s): fe_peak over
#      CAN within 5 % (and within the documented quantisation effect) of shmwire (about
#      7.5 minutes under emulation on this 2-core host, too long for make test)
# Under emulation the bench is slow (40 s of wall time for 1 s of bench time on a loaded
# 2-core host): the runs of steps 1-4 last 0.75 s of bench time, step 5's 5 s at 100 Hz frames.
IF=${CAN_IF:-vcan0}
FULL=0
[ "${1:-}" = --full ] && FULL=1
cd "${HIL_ROOT:-}/hil" || exit 1
T=$(mktemp -d "${TMPDIR:-/tmp}/canbench.XXXXXX") || exit 1
INST=canbench$$
BG=
trap '[ -n "$BG" ] && kill $BG 2>/dev/null; rm -rf "$T"' EXIT
pass=0
fail=0

# The documented effect of the CAN torque quantisation (docs/drivers.md), measured
# as the difference between the two shmwire references of step 1: the largest
# |fe_can(t) - fe_shmwire(t)| over a run, and |fe_peak difference|.
# A lockstep run is deterministic, so a shorter run is a prefix of a longer one and its
# largest difference is at most the longer one's.
TOL_FRAME_SHORT=0.088 # um, table2-1 cut to 1.5 s (measured 0.0877)
TOL_PEAK_FULL=0.63    # um, table2-1 7.5 s (measured 0.623: 42.403 vs 41.780)
TOL_FRAME_FULL=1.30   # um, table2-1 7.5 s (measured 1.293)

T0=$(date +%s)
ok() {
    echo "ok - $1 ($(($(date +%s) - T0)) s)"
    pass=$((pass + 1))
}
notok() {
    echo "not ok - $1"
    shift
    for l in "$@"; do echo "#   $l"; done
    fail=$((fail + 1))
}
check() { # NAME CONDITION-STATUS DETAIL...
    name=$1
    st=$2
    shift 2
    if [ "$st" -eq 0 ]; then ok "$name"; else notok "$name" "$@"; fi
}
note() { echo "# $*"; }

SC=scenarios/paper/table2-1.ini
SHORT_TICKS=7500 # 0.75 s at 10 kHz
SHORT="--set bench.duration_s=0.75"
QUANT="--set iod.adc_range_v=10.24 --set iod.adc_bits=11"
CANSET="--set iod.driver=socketcan --set controller.driver=socketcan --set iod.can_if=$IF"
EMU=$([ "${HIL_VM:-0}" = 1 ] && echo "qemu software emulation" || echo "this kernel, natively")

# run NAME ARGS...: hil run into $T/NAME, then its log as one CSV $T/NAME.csv (every
# data channel and the events: one export, the slow part under emulation); the exit
# status of the run.
run() {
    name=$1
    shift
    # shellcheck disable=SC2086
    hil run $SC --out "$T/$name" --instance "$INST" --quiet "$@" >"$T/$name.out" 2>&1
    r=$?
    hil log export "$T/$name/run.lcm" --channels cmd,drive,state,fb,ctrl,event >"$T/$name.csv" 2>/dev/null
    return $r
}
num() { # KEY RUN
    sed -n "s/^ *\"$1\": \([^,]*\),*$/\1/p" "$T/$2/summary.json" 2>/dev/null
}
# Columns of $T/RUN.csv: tick 1, cmd 3-5, drive 6-8, state 9-18, fb 19-21, ctrl 22-30
# (fe 27), then the tick's events (the first quote of a row opens them).
data() { # RUN: the data columns
    sed 's/,".*$//; s/,$//' "$T/$1.csv"
}
events() { # RUN: "tick,source:text; ..." of the ticks with events
    grep ',"' "$T/$1.csv" | sed 's/^\([0-9]*\),.*,"/\1,"/'
}
# The data of two runs are equal: every column from frame 2 on, state and fb from
# frame 0 (frame 1: shmwire's controller already has the feedback of frame 0 and
# enables the drive at 0 V; the CAN master gets its first answer at the next SYNC).
# Prints the first difference.
same() { # RUN-A RUN-B
    data "$1" | awk -F, -v OFS=, 'NR == 1 || $1 >= 2 { print; next } { o = $1; for (i = 9; i <= 21; i++) o = o "," $i; print o }' >"$T/a.csv"
    data "$2" | awk -F, -v OFS=, 'NR == 1 || $1 >= 2 { print; next } { o = $1; for (i = 9; i <= 21; i++) o = o "," $i; print o }' >"$T/b.csv"
    [ "$(wc -l <"$T/a.csv")" -gt 1000 ] || {
        echo "$1: no data ($(wc -l <"$T/a.csv") rows)"
        return 1
    }
    cmp -s "$T/a.csv" "$T/b.csv" && return 0
    diff "$T/a.csv" "$T/b.csv" | head -n 3 | cut -c 1-200
    return 1
}
# Largest |fe_a(t) - fe_b(t)| in um.
max_dfe() { # RUN-A RUN-B
    data "$1" | cut -d, -f27 >"$T/fa"
    data "$2" | cut -d, -f27 >"$T/fb"
    paste -d, "$T/fa" "$T/fb" | awk -F, 'NR > 1 && $1 != "" && $2 != "" {
        d = ($1 - $2) * 1e6; if (d < 0) d = -d; if (d > m) m = d; n++ }
        END { if (n == 0) print "nan"; else printf "%.4f\n", m }'
}
le() { awk -v a="$1" -v b="$2" 'BEGIN { exit !(a + 0 <= b + 0) }'; }
absdiff() { awk -v a="$1" -v b="$2" 'BEGIN { d = a - b; if (d < 0) d = -d; printf "%.4f\n", d }'; }

# candump in the background into FILE (kernel timestamps, -ta).
dump_start() {
    candump -ta "$IF" >"$1" 2>&1 &
    BG=$!
    sleep 0.3
}
dump_stop() {
    sleep 0.2
    kill "$BG" 2>/dev/null
    wait "$BG" 2>/dev/null
    BG=
}
# Waits until FILE has at least N lines with id 080 (the run's progress), max S s.
wait_syncs() { # FILE N S
    i=0
    while [ "$(grep -c ' 080 ' "$1" 2>/dev/null)" -lt "$2" ] && [ $i -lt $(($3 * 10)) ]; do
        sleep 0.1
        i=$((i + 1))
    done
}
# SYNC -> TPDO1 times from a candump log, from a cycle's first SYNC to the first TPDO1
# with its counter: "n p50 p99 max over-a-frame" [us].
latency() { # FILE PERIOD_US
    awk '
        function t(s) { gsub(/[()]/, "", s); return s + 0 }
        $3 == "080" { if ($5 != last) ts[$5] = t($1); last = $5 } # a SYNC sent again keeps its first time
        $3 == "181" && ($11 in ts) { print (t($1) - ts[$11]) * 1e6; delete ts[$11] }' "$1" |
        sort -n | awk -v per="$2" '{ a[NR] = $1; if ($1 > per) o++ }
        END { if (!NR) { print "0 nan nan nan 0"; exit }
              printf "%d %.0f %.0f %.0f %d\n", NR, a[int((NR + 1) * 0.5)], a[int(NR * 0.99) > 0 ? int(NR * 0.99) : 1], a[NR], o + 0 }'
}

# ---------------------------------------------------------------- 1. references
run shm $SHORT
r1=$?
run shmq $SHORT $QUANT
r2=$?
check "shmwire reference runs in this kernel (16-bit ADC; ADC quantising as the bus)" \
    $((r1 + r2)) "$(tail -n 3 "$T/shm.out" "$T/shmq.out")"
dq=$(max_dfe shm shmq)
note "quantisation effect here, 0.75 s: max |fe_16bit(t) - fe_0.01V(t)| = $dq um (documented $TOL_FRAME_SHORT); fe_peak $(num fe_peak_um shm) vs $(num fe_peak_um shmq) um"

# ---------------------------------------------------------------- 2. CAN lockstep
dump_start "$T/dump.txt"
run can $SHORT $CANSET
rc=$?
dump_stop
check "socketcan lockstep run over $IF completes" $rc "$(tail -n 5 "$T/can.out")" \
    "iod: $(tail -n 3 "$T/can/iod.log" 2>/dev/null)" "ctrld: $(tail -n 3 "$T/can/ctrld.log" 2>/dev/null)"
w=$(same can shmq)
check "CAN run equals shmwire with the bus's torque quantisation, frame for frame" $? "$w"
d=$(max_dfe can shm)
pc=$(num fe_peak_um can)
ps=$(num fe_peak_um shm)
dp=$(absdiff "$pc" "$ps")
le "$d" $TOL_FRAME_SHORT && le "$dp" $TOL_FRAME_SHORT
check "CAN vs shmwire (16-bit ADC): following error within the quantisation effect ($TOL_FRAME_SHORT um)" $? \
    "max |dfe| $d um, fe_peak $pc vs $ps um"
awk -v a="$pc" -v b="$ps" 'BEGIN { exit !(a > 0 && b > 0 && (a - b) / b <= 0.05 && (b - a) / b <= 0.05) }'
check "fe_peak over CAN within 5 % of shmwire ($pc vs $ps um)" $?
note "fe_peak_um: CAN $pc, shmwire $ps, shmwire at 0.01 V $(num fe_peak_um shmq); fe_rms_um: CAN $(num fe_rms_um can), shmwire $(num fe_rms_um shm); max |dfe| CAN-shmwire $d um"

# The frames on the bus: servo_frames 2, one cycle every 2 ticks, plus what the tallies
# say was sent again (a wait of over 20 ms: the host is slow or busy).
cycles=$((SHORT_TICKS / 2))
ev=$(events can)
tm=$(echo "$ev" | grep -o 'ctrld:CAN master: [0-9]* SYNC resent, [0-9]* RPDO resent')
td=$(echo "$ev" | grep -o 'iod:CAN drive: [0-9]* SYNC, [0-9]* RPDO, [0-9]* NMT, [0-9]* reanswered')
rs=$(echo "$tm" | awk '{ print $3 }')
rr=$(echo "$tm" | awk '{ print $6 }')
ra=$(echo "$td" | awk '{ print $9 }')
note "sent again: $rs SYNC, $rr RPDO; answered again: $ra"
counts=$(awk '$3 != "701" { n[$3 " " $4]++ } END { for (k in n) print k, n[k] }' "$T/dump.txt" | sort | tr '\n' ';')
want="000 [2] 1;080 [1] $((cycles + rs));181 [7] $((cycles - 1 + ra));201 [5] $((cycles + rr));281 [7] $((cycles - 1 + ra));"
nhb=$(grep -c ' 701   \[1\]' "$T/dump.txt")
# One heartbeat every 1000 ticks (100 ms) from tick 0, and the boot-up message.
whb=$(((SHORT_TICKS + 999) / 1000 + 1))
[ -n "$rs" ] && [ -n "$ra" ] && [ "$counts" = "$want" ] && [ "$nhb" -ge "$whb" ]
check "candump: NMT start, one SYNC and RPDO1 per servo cycle, TPDO1+TPDO2 answers, heartbeats (ids, lengths, counts)" $? \
    "got:  $counts $nhb heartbeats" "want: $want >= $whb heartbeats"
order=$(awk '
    function hex(s,   i, n) { n = 0; for (i = 1; i <= length(s); i++) n = n * 16 + index("0123456789ABCDEF", substr(s, i, 1)) - 1; return n }
    $3 == "080" && $5 == c { next } # sent again
    $3 == "080" { if (c != "" && hex($5) != hex(c) % 240 + 1) bad++; c = $5; st = 1; next }
    $3 == "181" { if ($11 != c || st < 1) bad++; else if (st == 1) st = 2; next }
    $3 == "281" { if ($11 != c || st < 2) bad++; else if (st == 2) st = 3; next }
    $3 == "201" { if ($9 != c || (st != 3 && !(st == 1 && c == "01"))) bad++; next }
    END { print bad + 0 }' "$T/dump.txt")
[ "$order" = 0 ]
check "candump: every cycle SYNC(c), TPDO1(c), TPDO2(c), RPDO1(c), counters 1..240 in turn" $? \
    "$order frames out of place; first frames:" "$(head -n 8 "$T/dump.txt")"
set -- $(latency "$T/dump.txt" 100)
note "SYNC -> TPDO1 (kernel timestamps, lockstep, $EMU): n $1, p50 $2 us, p99 $3 us, max $4 us; $5 over one frame (100 us)"
[ "$1" -eq $((cycles - 1)) ]
check "every SYNC after the first answered and timed ($1 of $((cycles - 1)))" $?
note "tallies: $(echo "$ev" | grep -o '[a-z]*:CAN [a-z]*[^;"]*' | tr '\n' '|')"

# ---------------------------------------------------------------- 3. NMT stop / start
# (With a feedback fault first, for the EMCY: 0.1 um of noise on both encoders, 0.2-0.4 s.)
NOISE="--set fault.n.kind=noise --set fault.n.start_s=0.2 --set fault.n.end_s=0.4 --set fault.n.sigma_m=1e-7"
dump_start "$T/dnmt.txt"
run nmt $SHORT $CANSET $NOISE &
RUNPID=$!
wait_syncs "$T/dnmt.txt" 1500 300
cansend "$IF" 000#0201
wait_syncs "$T/dnmt.txt" 3000 300
cansend "$IF" 000#0101
wait $RUNPID
rc=$?
dump_stop
ev=$(events nmt)
echo "$ev" | grep -q 'iod:NMT stop: node 1 stopped' &&
    echo "$ev" | grep -q 'drive disabled' &&
    echo "$ev" | grep -q 'ctrld:node 1 heartbeat: stopped'
check "cansend NMT stop: event in run.lcm, drive disabled, the master's heartbeat says stopped" $(($? + rc)) \
    "events: $(echo "$ev" | head -n 8 | tr '\n' '|')"
# Frames after frame 2 with the drive off: cmd and drive agree, and no force.
off=$(data nmt | awk -F, 'NR > 1 && $1 > 2 && $4 == 0 { n++ } END { print n + 0 }')
leak=$(data nmt | awk -F, 'NR > 1 && $1 > 2 && $4 == 0 && ($7 != 0 || $13 != 0) { n++ } END { print n + 0 }')
[ "$off" -gt 100 ] && [ "$leak" = 0 ]
check "while NMT-stopped: cmd.enable 0 -> drive.enable 0 -> no drive force ($off frames)" $? \
    "$leak frames with drive.enable or force while cmd.enable 0"
nen=$(echo "$ev" | grep -o 'drive enabled by the controller' | wc -l)
echo "$ev" | grep -q 'iod:NMT start: node 1 operational' && [ "$nen" -ge 2 ]
check "cansend NMT start: the drive is enabled again" $? "$nen enable events; events: $(echo "$ev" | tr '\n' '|' | head -c 600)"
# The EMCY frames of the noise fault: 0x7300 with the noise bit (0x10) in the flags, then
# the reset (0x0000) once the feedback was clean for 0.1 s; the master saw them. (After
# NMT start the axis catches up with its trajectory faster than the encoder interface
# counts, a feedback fault of its own that the short run may end during: the reset
# looked for is the first one after the noise fault's EMCY.)
emcy=$(awk '$3 == "081" && $4 == "[8]" { print $5 $6 "/" $8 }' "$T/dnmt.txt" | tr '\n' ' ')
first=$(echo "$emcy" | awk '{ print $1 }')
reset=$(echo "$emcy" | awk '{ for (i = 2; i <= NF; i++) if ($i == "0000/00") { print $i; exit } }')
fl=$(echo "$first" | cut -d/ -f2)
[ "$(echo "$first" | cut -d/ -f1)" = 0073 ] && [ $((0x${fl:-0} & 0x10)) -ne 0 ] && [ "$reset" = 0000/00 ] &&
    echo "$ev" | grep -q 'iod:EMCY 0x7300 sent' && echo "$ev" | grep -q 'ctrld:EMCY from node 1: 0x7300'
check "a feedback fault: EMCY 0x081 with code 0x7300 and the fault's flag, then the reset; events on both ends" $? \
    "EMCY frames (code/flags): $emcy" "$(echo "$ev" | grep EMCY | head -n 4)"
rm -rf "$T/nmt" "$T/nmt.csv"

# ---------------------------------------------------------------- 4. disturbances
dump_start "$T/ddis.txt"
(
    HIL_CAN_DROP=499
    export HIL_CAN_DROP
    run dis $SHORT $CANSET --kill iod@0.55 --kill ctrld@0.65
) &
RUNPID=$!
wait_syncs "$T/ddis.txt" 500 300
dump_stop # candump itself would not keep up with the flood
(
    cangen "$IF" -I 123 -L 8 -g 0 -n 20000  # other ids at full speed: the kernel filters them
    cangen "$IF" -I 201 -L 3 -g 0 -n 3000   # RPDO1 of length 3 at full speed: a flood
    cangen "$IF" -I 201 -L 3 -g 1 -n 300    # RPDO1 of length 3
    cangen "$IF" -I 601 -L 8 -g 1 -n 200    # SDO request: unknown function for node 1
    cangen "$IF" -e -I 201 -L 5 -g 1 -n 100 # extended frame on the RPDO1 id
    cangen "$IF" -I 080 -L 2 -g 1 -n 50     # SYNC of length 2
    cangen "$IF" -R -I 201 -g 1 -n 50       # remote request on RPDO1
    ip link set "$IF" down
    sleep 1
    ip link set "$IF" up
) >"$T/cangen.out" 2>&1
wait $RUNPID
rc=$?
ev=$(events dis)
tallies=$(echo "$ev" | grep -o 'iod:CAN drive dropped: [^;"]*' | tail -n 1)
# 3500 malformed frames on the drive's ids and 200 for an unknown function. The flood
# may fill the socket's receive queue: what the kernel dropped is counted as overflow
# (SO_RXQ_OVFL), so every malformed frame is either counted as such or in the overflow
# (which may also hold the bench's own frames, sent again: the run is still the same).
echo "$tallies" | awk -F '[ ,:]+' '$6 == "malformed" && $14 == "overflow" {
    m = $5; u = $7; s = $10; o = $13; ok = m <= 3500 && m + o >= 3500 && m >= 500 && u == 200 && s == 0 }
    END { exit !ok }'
check "cangen floods: 3500 malformed frames (3000 at full speed) counted as malformed or kernel overflow, 200 unknown-id counted, all dropped" $(($? + rc)) \
    "$tallies" "cangen: $(head -c 300 "$T/cangen.out")" "$(tail -n 3 "$T/dis.out")"
note "$tallies"
nrep=$(echo "$ev" | grep -c 'iod:CAN frames dropped')
[ "$nrep" -ge 1 ] && [ "$nrep" -le 16 ]
check "the counts come as an event now and then ($nrep events), not one per frame" $?
echo "$ev" | grep -q "iod:CAN $IF down" && echo "$ev" | grep -q "iod:CAN $IF up again" &&
    echo "$ev" | grep -q "ctrld:CAN $IF down" && echo "$ev" | grep -q "ctrld:CAN $IF up again"
check "ip link set $IF down / up: down and up events from the drive and the master" $? \
    "events: $(echo "$ev" | grep -i "$IF" | head -n 6 | tr '\n' '|')"
echo "$ev" | grep -q 'hil:iod died' && echo "$ev" | grep -q 'hil:ctrld died'
check "iod and ctrld killed mid-run and restarted" $? "$(echo "$ev" | grep -i 'died\|resumed' | head -n 4)"
t=$(echo "$ev" | grep -o 'ctrld:CAN master: [^;"]*')
echo "$t" | grep -q 'master: [1-9][0-9]* SYNC resent, [1-9][0-9]* RPDO resent'
check "every 499th frame lost on purpose (HIL_CAN_DROP): SYNC and RPDO sent again" $? "$t"
note "$t"
w=$(same dis can)
check "the run with all of that is the undisturbed run, frame for frame" $? "$w"
rm -rf "$T/dis" "$T/dis.csv"

# ---------------------------------------------------------------- 5. realtime
# 100 Hz frames (servo 50 Hz) for 5 s; the following-error limit is opened so that a
# slow, emulated host cannot end the run early: what is looked at here is the bus. The
# emulated bench needs about 5 ms a frame, so at 1 kHz frames it overruns nearly every
# frame and the share of SYNCs answered in time is the host's load (in one CI run 222 of
# 475, here 539 of 547); at 100 Hz (242 of 246 here) what is checked is the driver. The
# reply times are reported, not judged; what must hold is that the SYNCs the master sent
# were answered.
dump_start "$T/drt.txt"
run rt --mode realtime --set bench.frame_hz=100 --set controller.fe_limit_m=0.1 --set bench.duration_s=5 $CANSET
rc=$?
dump_stop
ev=$(events rt)
lat=$(echo "$ev" | grep -o 'ctrld:SYNC->TPDO1: [^;"]*')
timed=$(echo "$lat" | awk '{ print $2 }')
sent=$(echo "$lat" | awk '{ print $4 }')
note "realtime, 100 Hz frames ($EMU), the master's kernel timestamps: ${lat#ctrld:}"
set -- $(latency "$T/drt.txt" 10000)
note "realtime, candump's view (it may lose frames while the SCHED_FIFO bench has the CPU): n $1, p50 $2 us, p99 $3 us, max $4 us, $5 over one frame; fe_peak $(num fe_peak_um rt) um, overruns $(num overruns rt)"
note "$(echo "$ev" | grep -o 'iod:CAN drive: [^;"]*')"
[ "$rc" = 0 ] && [ -n "$sent" ] && [ "$sent" -ge 100 ] && [ $((timed * 10)) -ge $(((sent - 1) * 9)) ]
check "realtime over CAN: the run completes, the SYNCs answered ($timed of $sent timed by the master)" $? \
    "exit $rc; $lat" "$(tail -n 4 "$T/rt.out")"

# ---------------------------------------------------------------- 6. the whole scenario
[ "$FULL" = 1 ] && {
    run shmfull
    r1=$?
    run canfull $CANSET
    r2=$?
    pc=$(num fe_peak_um canfull)
    ps=$(num fe_peak_um shmfull)
    d=$(max_dfe canfull shmfull)
    dp=$(absdiff "$pc" "$ps")
    awk -v a="$pc" -v b="$ps" 'BEGIN { exit !(a > 0 && b > 0 && (a - b) / b <= 0.05 && (b - a) / b <= 0.05) }'
    check "table2-1 (7.5 s): fe_peak over CAN within 5 % of shmwire ($pc vs $ps um)" $(($? + r1 + r2)) \
        "$(tail -n 3 "$T/canfull.out")"
    le "$dp" $TOL_PEAK_FULL && le "$d" $TOL_FRAME_FULL
    check "table2-1 (7.5 s): within the documented quantisation effect (peak $TOL_PEAK_FULL um, per frame $TOL_FRAME_FULL um)" $? \
        "|fe_peak difference| $dp um, max |dfe| $d um"
    note "table2-1 7.5 s: fe_peak_um CAN $pc, shmwire $ps; fe_rms_um CAN $(num fe_rms_um canfull), shmwire $(num fe_rms_um shmfull); max |dfe| $d um"
}

echo "$pass passed, $fail failed"
[ "$fail" -eq 0 ]
