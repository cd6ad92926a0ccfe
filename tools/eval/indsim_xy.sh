#!/usr/bin/env bash
# indsim_xy: an X-Y table from two indsim axes, for the ISO 230-4 circular test.
#
# The axes are mechanically independent (a stacked table's coupling is only each axis's
# own mass), so each axis is one indsim run on its own reference; the table's path is the
# two true table positions side by side. tools/eval/indsim.md has the details.
#
#   tools/eval/indsim_xy.sh --x ref_x.csv --y ref_y.csv --out xy.csv \
#       [--x-args 'indsim options'] [--y-args 'indsim options'] [--keep DIR] \
#       [-- indsim options for both]
#
# Each axis runs `indsim --controller ctrld --quiet --ref REF --out DIR/AXIS.csv`, then
# the options after --, then its own --x-args / --y-args (later options win). xy.csv is
# t_s,x_m,y_m: the records' x_table_true_m, row by row; the two records must have the
# same rows and times. Run from the repository root (build/bin/indsim, params/).
set -euo pipefail

INDSIM=${INDSIM:-build/bin/indsim}
ref_x='' ref_y='' out='' keep='' x_args='' y_args=''

usage() {
    sed -n '2,15p' "$0" | sed 's/^# \{0,1\}//'
    exit "${1:-1}"
}

while [ $# -gt 0 ]; do
    case $1 in
    --x) ref_x=$2; shift 2 ;;
    --y) ref_y=$2; shift 2 ;;
    --out) out=$2; shift 2 ;;
    --x-args) x_args=$2; shift 2 ;;
    --y-args) y_args=$2; shift 2 ;;
    --keep) keep=$2; shift 2 ;;
    --help) usage 0 ;;
    --) shift; break ;;
    *) echo "indsim_xy: unknown argument '$1' (try --help)" >&2; exit 1 ;;
    esac
done
if [ -z "$ref_x" ] || [ -z "$ref_y" ] || [ -z "$out" ]; then
    echo "indsim_xy: --x, --y and --out are required (try --help)" >&2
    exit 1
fi

if [ -n "$keep" ]; then
    dir=$keep
    mkdir -p "$dir"
else
    dir=$(mktemp -d /tmp/indsim_xy.XXXXXX)
    trap 'rm -rf "$dir"' EXIT
fi

read -r -a xa <<<"$x_args"
read -r -a ya <<<"$y_args"
"$INDSIM" --controller ctrld --quiet --ref "$ref_x" --out "$dir/x.csv" "$@" "${xa[@]}"
"$INDSIM" --controller ctrld --quiet --ref "$ref_y" --out "$dir/y.csv" "$@" "${ya[@]}"

# Joined by row; the columns found by name.
awk -F, -v yfile="$dir/y.csv" -v out="$out.part" '
function col(hdr, name, path,    n, i, f) {
    n = split(hdr, f, ",")
    for (i = 1; i <= n; i++)
        if (f[i] == name)
            return i
    printf "indsim_xy: %s: no column %s\n", path, name > "/dev/stderr"
    bad = 1
    exit 1
}
NR == 1 {
    if ((getline yh < yfile) <= 0) {
        printf "indsim_xy: %s: empty\n", yfile > "/dev/stderr"
        bad = 1
        exit 1
    }
    xt = col($0, "t_s", FILENAME); xc = col($0, "x_table_true_m", FILENAME)
    yt = col(yh, "t_s", yfile); yc = col(yh, "x_table_true_m", yfile)
    print "t_s,x_m,y_m" > out
    next
}
{
    if ((getline yl < yfile) <= 0) {
        printf "indsim_xy: %s has more rows than %s\n", FILENAME, yfile > "/dev/stderr"
        bad = 1
        exit 1
    }
    split(yl, y, ",")
    if ($xt != y[yt]) {
        printf "indsim_xy: row %d: t_s %s (x) and %s (y) differ\n", NR - 1, $xt, y[yt] > "/dev/stderr"
        bad = 1
        exit 1
    }
    print $xt "," $xc "," y[yc] > out
}
END {
    if (bad)
        exit 1
    if ((getline yl < yfile) > 0) {
        printf "indsim_xy: %s has more rows than %s\n", yfile, FILENAME > "/dev/stderr"
        exit 1
    }
}' "$dir/x.csv" || { rm -f "$out.part"; exit 1; }
mv "$out.part" "$out"
