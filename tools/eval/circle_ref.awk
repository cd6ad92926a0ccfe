# circle_ref.awk: one axis's reference for a circle (ISO 230-4's circular test), in the
# format indsim --ref reads (t_s,x_ref_m,v_ref_mps,a_ref_mps2, t_s from 0 at rate).
#
#   x = cx + R cos(th), y = cy + R sin(th), from th = 0 counter-clockwise: the path speed
#   ramps up linearly over ta seconds, one turn at feed F (m/s), ramps down over ta,
#   then hold seconds at rest. The start (cx + R, cy) is at rest on both axes.
#
#   awk -v ax=x -v R=0.01 -v F=0.016666666666666666 -v ta=0.2 -v cx=0.075 -v cy=0.075 \
#       -v rate=10000 -v hold=0.2 -f tools/eval/circle_ref.awk > ref_x.csv
#   (ax=y for the other axis; -v cw=1 runs clockwise; -v turns=2 goes round twice, so
#   that a whole turn lies between the ramps)
BEGIN {
    if (!(R > 0 && F > 0 && ta > 0 && rate > 0) || (ax != "x" && ax != "y")) {
        print "circle_ref.awk: need -v ax=x|y, R > 0, F > 0, ta > 0, rate > 0" > "/dev/stderr"
        exit 1
    }
    if (turns == "")
        turns = 1
    w = F / R; T = turns * 2 * 3.141592653589793 / w + ta; dir = cw ? -1 : 1
    print "t_s,x_ref_m,v_ref_mps,a_ref_mps2"
    n = int((T + hold) * rate + 0.5)
    for (k = 0; k <= n; k++) {
        t = k / rate
        if (t < ta) {
            th = 0.5 * w * t * t / ta; wd = w * t / ta; al = w / ta
        } else if (t < T - ta) {
            th = w * (t - ta / 2); wd = w; al = 0
        } else if (t < T) {
            r = T - t; th = w * (T - ta) - 0.5 * w * r * r / ta; wd = w * r / ta; al = -w / ta
        } else {
            th = w * (T - ta); wd = 0; al = 0
        }
        th *= dir; wd *= dir; al *= dir
        if (ax == "x") {
            p = cx + R * cos(th); v = -R * sin(th) * wd
            a = -R * cos(th) * wd * wd - R * sin(th) * al
        } else {
            p = cy + R * sin(th); v = R * cos(th) * wd
            a = -R * sin(th) * wd * wd + R * cos(th) * al
        }
        printf "%.17g,%.17g,%.17g,%.17g\n", t, p, v, a
    }
}
