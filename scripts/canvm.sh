#!/usr/bin/env bash
# shellcheck disable=SC2012 # ls on names this script chose itself
# canvm.sh: run a test script where a vcan0 SocketCAN interface exists.
#
# On a kernel with vcan (a normal distribution kernel, as root) the script runs
# natively; on a kernel built without CAN it boots Debian's stock kernel under
# qemu with a small busybox initramfs, creates vcan0 there and runs the script
# inside. docs/canvm.md says how it works and what it caches.
#
#   scripts/canvm.sh [--native|--vm|--auto] [--bin DIR]... [--file SRC:DEST]...
#                    [--timeout S] -- SCRIPT [ARGS...]
#
#   scripts/canvm.sh -- tests/can/smoke.sh
#   scripts/canvm.sh --vm --bin build/bin --file params:/hil/params -- tests/can/x.sh
#
# Exit status: SCRIPT's own status; 124 when --timeout ran out; 125 when the
# harness itself failed (missing package, kernel download, no result marker).
#
# The script sees (natively and in the VM alike):
#   HIL_VM    1 inside the VM, 0 natively
#   HIL_BIN   the folder holding every --bin file (/hil/bin in the VM), also on PATH
#   HIL_ROOT  prefix of the --file destinations: "" in the VM (DEST is where the
#             file is), a temporary folder natively ("$HIL_ROOT$DEST" is the file)
#
# Environment: CANVM_CACHE (default <repo>/build/canvm/cache) holds the
# downloaded kernel; CANVM_KERNEL_PKG forces a linux-image package name;
# CANVM_QEMU_MEM (MiB, default 1024) and CANVM_QEMU_SMP (default 2);
# CANVM_APPEND adds kernel command-line arguments; CANVM_KEEP=1
# keeps the temporary folder (initramfs tree, console log) for debugging.
set -euo pipefail

PROG=canvm
REPO=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
CACHE=${CANVM_CACHE:-$REPO/build/canvm/cache}
EXIT_TIMEOUT=124
EXIT_HARNESS=125

# Kernel modules to load, in this order; their dependencies (read from each
# module's "depends=" field) are added before them.
CAN_MODULES=(can can-raw can-dev vcan)
# Host tools copied into the VM over busybox's applets of the same name:
# iproute2's ip (busybox's cannot do everything a test needs), bash (which is
# also /bin/sh there: busybox-static's sh runs its own applets before PATH, so
# under it "ip" would always be busybox's), chrt (busybox has none), and the
# coreutils/util-linux/findutils tools that run another command (busybox's
# would again prefer their own applets to the programs on PATH).
HOST_TOOLS=(ip bash chrt taskset env timeout nohup nice xargs setsid)
CAN_TOOLS_MIN=(candump cansend cangen cansequence)

# Kernel arguments for the bench's timing under software emulation: the guest
# calls the emulated TSC unstable and falls back to the HPET, where one
# clock_gettime is a trapped MMIO read (about 9 us instead of 0.2 us) and
# 1 ms clock_nanosleep wake-ups are up to hundreds of ms late; the TSC that
# qemu emulates is derived from the host clock and is consistent across vCPUs.
KERNEL_TUNING="tsc=reliable"

msg() { printf '%s: %s\n' "$PROG" "$*" >&2; }
die() {
    printf '%s: ERROR: %s\n' "$PROG" "$*" >&2
    exit "$EXIT_HARNESS"
}

usage() {
    sed -n '3,/^set -euo/p' "${BASH_SOURCE[0]}" | sed '$d; s/^# \{0,1\}//'
}

# ---------------------------------------------------------------- options
mode=auto
bins=()
files=()
timeout_s=300
while [ $# -gt 0 ]; do
    case "$1" in
    --native) mode=native ;;
    --vm) mode=vm ;;
    --auto) mode=auto ;;
    --bin)
        [ $# -ge 2 ] || die "--bin needs a folder"
        bins+=("$2")
        shift
        ;;
    --bin=*) bins+=("${1#--bin=}") ;;
    --file)
        [ $# -ge 2 ] || die "--file needs SRC:DEST"
        files+=("$2")
        shift
        ;;
    --file=*) files+=("${1#--file=}") ;;
    --timeout)
        [ $# -ge 2 ] || die "--timeout needs a number of seconds"
        timeout_s=$2
        shift
        ;;
    --timeout=*) timeout_s=${1#--timeout=} ;;
    -h | --help)
        usage
        exit 0
        ;;
    --)
        shift
        break
        ;;
    *) die "unknown option '$1' (SCRIPT goes after '--'; see --help)" ;;
    esac
    shift
done
[ $# -ge 1 ] || die "no SCRIPT given: usage: canvm.sh [options] -- SCRIPT [ARGS...]"
[[ "$timeout_s" =~ ^[1-9][0-9]*$ ]] || die "--timeout '$timeout_s' is not a positive whole number of seconds"

# A path given by the user: relative to the current folder, else to the repo.
resolve() {
    if [ -e "$1" ]; then
        readlink -f -- "$1"
    elif [[ "$1" != /* ]] && [ -e "$REPO/$1" ]; then
        readlink -f -- "$REPO/$1"
    else
        return 1
    fi
}

script=$(resolve "$1") || { [[ "$1" != */* ]] && script=$(command -v -- "$1" 2>/dev/null) && [[ "$script" == /* ]]; } || die "SCRIPT '$1' not found (looked in $(pwd) and $REPO)"
[ -f "$script" ] || die "SCRIPT '$1' is not a file"
shift
script_args=("$@")

bin_dirs=()
for d in "${bins[@]+"${bins[@]}"}"; do
    p=$(resolve "$d") || die "--bin '$d': no such folder"
    [ -d "$p" ] || die "--bin '$d' is not a folder"
    bin_dirs+=("$p")
done
file_srcs=()
file_dests=()
for f in "${files[@]+"${files[@]}"}"; do
    [[ "$f" == *:* ]] || die "--file '$f': expected SRC:DEST"
    src=${f%:*}
    dest=${f##*:}
    [[ "$dest" == /* ]] || die "--file '$f': DEST '$dest' must be an absolute path"
    p=$(resolve "$src") || die "--file '$f': SRC '$src' not found"
    file_srcs+=("$p")
    file_dests+=("$dest")
done

# ---------------------------------------------------------------- cleanup
TMP=$(mktemp -d "${TMPDIR:-/tmp}/canvm.XXXXXX")
QEMU_PID=
TIMEOUT_PID=
NATIVE_VCAN=
# shellcheck disable=SC2317 # called through the trap
cleanup() {
    local rc=$?
    trap - EXIT INT TERM HUP
    if [ -n "$TIMEOUT_PID" ]; then kill "$TIMEOUT_PID" 2>/dev/null || true; fi
    if [ -s "$TMP/qemu.pid" ]; then
        QEMU_PID=$(cat "$TMP/qemu.pid" 2>/dev/null || true)
    fi
    # Only a live qemu of ours: the pid file may outlive it and the pid be reused.
    if [ -n "$QEMU_PID" ] && tr '\0' ' ' <"/proc/$QEMU_PID/cmdline" 2>/dev/null | grep -q -- "-pidfile $TMP/qemu.pid"; then
        kill "$QEMU_PID" 2>/dev/null || true
        for _ in 1 2 3 4 5 6 7 8 9 10; do
            kill -0 "$QEMU_PID" 2>/dev/null || break
            sleep 0.2
        done
        kill -9 "$QEMU_PID" 2>/dev/null || true
    fi
    if [ -n "$NATIVE_VCAN" ]; then ip link del dev "$NATIVE_VCAN" 2>/dev/null || true; fi
    if [ -n "${CANVM_KEEP:-}" ]; then
        msg "CANVM_KEEP: kept $TMP (root/ is the initramfs tree, initrd.gz, console.log)"
    else
        rm -rf "$TMP"
    fi
    exit "$rc"
}
trap cleanup EXIT
trap 'exit 130' INT
trap 'exit 143' TERM
trap 'exit 129' HUP

# ---------------------------------------------------------------- native
can_native() {
    [ "$(id -u)" -eq 0 ] || return 1
    command -v ip >/dev/null 2>&1 || return 1
    modprobe vcan >/dev/null 2>&1 || true
    ip link add dev hilvcantest type vcan >/dev/null 2>&1 || return 1
    ip link del dev hilvcantest >/dev/null 2>&1 || true
    return 0
}

# The --bin files and --file destinations laid out under $TMP/native so that a
# script can use the same $HIL_BIN and "$HIL_ROOT$DEST" names as in the VM.
run_native() {
    [ "$(id -u)" -eq 0 ] || die "--native needs root (to create vcan0)"
    command -v ip >/dev/null 2>&1 || die "no 'ip' command: install iproute2"
    modprobe vcan >/dev/null 2>&1 || true
    if ip link show dev vcan0 >/dev/null 2>&1; then
        [[ "$(ip -details link show dev vcan0 2>&1)" == *vcan\ * ]] ||
            die "vcan0 exists on this host and is not a vcan interface"
        msg "vcan0 already exists; using it (it is left in place afterwards)"
    else
        ip link add dev vcan0 type vcan ||
            die "cannot create vcan0: 'ip link add dev vcan0 type vcan' failed (no vcan in this kernel? try --vm)"
        NATIVE_VCAN=vcan0
    fi
    ip link set up vcan0 || die "'ip link set up vcan0' failed"

    local hbin=$TMP/native/bin hroot=$TMP/native/root i
    mkdir -p "$hbin" "$hroot"
    for d in "${bin_dirs[@]+"${bin_dirs[@]}"}"; do cp -RL -- "$d/." "$hbin/"; done
    for i in "${!file_srcs[@]}"; do copy_to "${file_srcs[$i]}" "$hroot" "${file_dests[$i]}"; done
    # A script without its x bit runs through its #! interpreter (else sh);
    # the user's file is left as it is.
    local cmd=("$script") line=''
    if [ ! -x "$script" ]; then
        IFS= read -r line <"$script" || true
        if [[ "$line" == '#!'* ]]; then
            read -r -a cmd <<<"${line#\#!}"
            cmd+=("$script")
        else
            cmd=(sh "$script")
        fi
    fi

    msg "running natively: $script ${script_args[*]+"${script_args[*]}"}"
    local rc=0
    HIL_VM=0 HIL_BIN=$hbin HIL_ROOT=$hroot PATH=$hbin:$PATH \
        "${cmd[@]}" "${script_args[@]+"${script_args[@]}"}" </dev/null || rc=$?
    msg "script exited with status $rc"
    exit "$rc"
}

# copy_to SRC ROOT DEST: SRC (file or folder) to ROOT/DEST; a DEST ending in /
# is a folder to copy into.
copy_to() {
    local src=$1 root=$2 dest=$3
    if [[ "$dest" == */ ]]; then
        mkdir -p "$root$dest"
        cp -RL -- "$src" "$root$dest"
    elif [ -d "$src" ]; then
        mkdir -p "$root$dest"
        cp -RL -- "$src/." "$root$dest/"
    else
        mkdir -p "$(dirname "$root$dest")"
        cp -L -- "$src" "$root$dest"
    fi
}

# ---------------------------------------------------------------- host checks
check_vm_host() {
    local missing=() t
    command -v qemu-system-x86_64 >/dev/null 2>&1 || missing+=("qemu-system-x86 (qemu-system-x86_64)")
    [ -x /bin/busybox ] && /bin/busybox --list-full >/dev/null 2>&1 || missing+=("busybox-static (/bin/busybox)")
    command -v cpio >/dev/null 2>&1 || missing+=("cpio")
    command -v gzip >/dev/null 2>&1 || missing+=("gzip")
    for t in "${CAN_TOOLS_MIN[@]}"; do
        command -v "$t" >/dev/null 2>&1 || missing+=("can-utils ($t)")
    done
    command -v ldd >/dev/null 2>&1 || missing+=("libc-bin (ldd)")
    command -v dpkg >/dev/null 2>&1 || missing+=("dpkg (dpkg -x)")
    command -v apt-get >/dev/null 2>&1 || missing+=("apt (apt-get download)")
    if [ ${#missing[@]} -gt 0 ]; then
        msg "ERROR: cannot boot the CAN test VM; missing on this host:"
        for t in "${missing[@]}"; do msg "  - $t"; done
        msg "install them with: sudo scripts/deps.sh   (or: sudo apt-get install -y qemu-system-x86 busybox-static cpio can-utils iproute2)"
        exit "$EXIT_HARNESS"
    fi
    if file -L /bin/busybox 2>/dev/null | grep -q 'dynamically linked'; then
        die "/bin/busybox is dynamically linked; install busybox-static"
    fi
    local ipbin
    ipbin=$(command -v ip 2>/dev/null) || die "no 'ip' command: install iproute2"
    "$ipbin" -V 2>&1 | grep -q iproute2 ||
        die "'$ipbin' is not iproute2's ip (busybox's cannot create vcan links): install iproute2"
}

# ---------------------------------------------------------------- kernel cache
# Prints the linux-image package name and version to use, "NAME VERSION".
# apt-cache takes most of a second here, so the answer is kept in the cache
# until the package lists change.
kernel_pkg() {
    local stamp memo=$CACHE/kernel-pkg
    stamp="${CANVM_KERNEL_PKG:-} $(stat -c '%n %Y %s' /var/lib/apt/lists/*Packages* 2>/dev/null | cksum)"
    if [ -f "$memo" ] && [ "$(head -n 1 "$memo")" = "$stamp" ]; then
        sed -n 2p "$memo"
        return 0
    fi
    local r
    r=$(kernel_pkg_apt)
    if [[ "$r" != *" cached" ]] && mkdir -p "$CACHE" 2>/dev/null; then
        printf '%s\n%s\n' "$stamp" "$r" >"$memo.$$" && mv "$memo.$$" "$memo"
    fi
    echo "${r% cached}"
}

kernel_pkg_apt() {
    local pkg='' ver=''
    if [ -n "${CANVM_KERNEL_PKG:-}" ]; then
        pkg=$CANVM_KERNEL_PKG
    else
        # "Depends: linux-image-6.1.0-58-amd64 (= 6.1.194-1)"
        local dep
        dep=$(apt-cache show --no-all-versions linux-image-amd64 2>/dev/null |
            sed -n 's/^Depends:.*\(linux-image-[0-9][^ ,]*-amd64\)\( *(= *\([^)]*\))\)\{0,1\}.*/\1 \3/p' | head -n 1)
        pkg=${dep%% *}
        ver=${dep#* }
    fi
    if [ -n "$pkg" ]; then
        if [ -z "$ver" ] || [ "$ver" = "$pkg" ]; then
            ver=$(apt-cache policy "$pkg" 2>/dev/null | sed -n 's/^ *Candidate: *//p' | head -n 1)
        fi
        if [ -n "$ver" ] && [ "$ver" != "(none)" ]; then
            echo "$pkg $ver"
            return 0
        fi
    fi
    # No package lists: fall back to the newest kernel already in the cache.
    local newest
    newest=$(ls -1dt "$CACHE"/linux-image-*/.complete 2>/dev/null | head -n 1 || true)
    if [ -n "$newest" ]; then
        newest=$(basename "$(dirname "$newest")")
        msg "warning: apt cannot tell which kernel linux-image-amd64 depends on; using the cached $newest"
        echo "${newest%_*} ${newest##*_} cached"
        return 0
    fi
    msg "ERROR: cannot find the kernel package: 'apt-cache show linux-image-amd64' names no linux-image-*-amd64 package${pkg:+ (or $pkg has no candidate version)}."
    msg "The package lists are probably missing or stale; run:  sudo apt-get update"
    msg "(or set CANVM_KERNEL_PKG=linux-image-VERSION-amd64)"
    exit "$EXIT_HARNESS"
}

# mod_depends FILE: the comma-separated "depends=" field of a .ko, as lines.
mod_depends() {
    tr '\0' '\n' <"$1" | sed -n 's/^depends=//p' | head -n 1 | tr ',' '\n' | sed '/^$/d'
}

# extract_vmlinux BZIMAGE OUT: the uncompressed kernel ELF inside a bzImage,
# when it has a PVH entry point. qemu boots that directly (-kernel vmlinux),
# which saves the guest's own decompression: about 2.5 s of the 6 s boot under
# software emulation. Fails (and the bzImage is booted) on anything unexpected.
extract_vmlinux() {
    local in=$1 out=$2 magic dec off
    for magic in xz zstd gzip; do
        case $magic in
        xz) off=$(LC_ALL=C grep -obUaP '\xfd7zXZ\x00' "$in" 2>/dev/null | head -n 1 | cut -d: -f1) dec=(xz -dc --single-stream) ;;
        zstd) off=$(LC_ALL=C grep -obUaP '\x28\xb5\x2f\xfd' "$in" 2>/dev/null | head -n 1 | cut -d: -f1) dec=(zstd -qdc) ;;
        gzip) off=$(LC_ALL=C grep -obUaP '\x1f\x8b\x08' "$in" 2>/dev/null | head -n 1 | cut -d: -f1) dec=(gzip -dc) ;;
        esac
        [ -n "$off" ] || continue
        command -v "${dec[0]}" >/dev/null 2>&1 || continue
        tail -c +$((off + 1)) "$in" | "${dec[@]}" >"$out" 2>/dev/null || true
        # An ELF with the Xen PVH entry note (XEN_ELFNOTE_PHYS32_ENTRY, 0x12).
        if [ -s "$out" ] && command -v readelf >/dev/null 2>&1 &&
            readelf -n "$out" 2>/dev/null | grep -A1 -E '^ *Xen' | grep -q -E '0x00000012|PHYS32_ENTRY'; then
            return 0
        fi
    done
    rm -f "$out"
    return 1
}

# prepare_kernel NAME VERSION: fills $CACHE/NAME_VERSION with vmlinuz,
# modules/*.ko (uncompressed) and modules/order; sets KDIR.
prepare_kernel() {
    local pkg=$1 ver=$2
    KDIR=$CACHE/${pkg}_$ver
    local want="modules: ${CAN_MODULES[*]}; vmlinux: pvh"
    if [ -f "$KDIR/.complete" ] && [ "$(cat "$KDIR/.complete")" = "$want" ]; then
        return 0
    fi
    mkdir -p "$CACHE"
    if command -v flock >/dev/null 2>&1; then
        exec 9>"$CACHE/.lock"
        flock 9
        if [ -f "$KDIR/.complete" ] && [ "$(cat "$KDIR/.complete")" = "$want" ]; then
            exec 9>&-
            return 0
        fi
    fi
    local t0=$SECONDS
    local dl=$CACHE/deb
    mkdir -p "$dl"
    local deb
    deb=$(ls -1 "$dl/${pkg}_${ver//:/%3a}_"*.deb 2>/dev/null | head -n 1 || true)
    if [ -z "$deb" ]; then
        msg "downloading $pkg $ver (about 70 MB) into $dl"
        local aptopt=()
        # apt drops to the _apt user to download, which cannot write a root-owned
        # folder; as root, download as root (quietly) instead.
        [ "$(id -u)" -ne 0 ] || aptopt=(-o APT::Sandbox::User=root)
        if ! (cd "$dl" && apt-get download "${aptopt[@]+"${aptopt[@]}"}" "$pkg=$ver") >"$TMP/apt.log" 2>&1; then
            cat "$TMP/apt.log" >&2
            msg "ERROR: 'apt-get download $pkg=$ver' failed (in $dl); output above."
            msg "If it says the package or version is unknown or 404 Not Found, the package lists are stale; run:  sudo apt-get update"
            exit "$EXIT_HARNESS"
        fi
        deb=$(ls -1 "$dl/${pkg}_"*.deb 2>/dev/null | head -n 1 || true)
        [ -n "$deb" ] || die "apt-get download $pkg=$ver succeeded but left no .deb in $dl"
        # Older downloads of other kernels are no longer needed.
        find "$dl" -maxdepth 1 -name '*.deb' ! -name "$(basename "$deb")" -delete
    fi
    msg "extracting $(basename "$deb")"
    local x=$TMP/kx
    mkdir -p "$x"
    dpkg -x "$deb" "$x" || die "dpkg -x $deb failed (corrupt download? delete $dl and retry)"
    local vmlinuz
    vmlinuz=$(ls -1 "$x"/boot/vmlinuz-* 2>/dev/null | head -n 1 || true)
    [ -n "$vmlinuz" ] || die "$deb has no boot/vmlinuz-*"
    local kver=${vmlinuz##*/vmlinuz-}
    local mroot=$x/lib/modules/$kver
    [ -d "$mroot" ] || mroot=$x/usr/lib/modules/$kver
    [ -d "$mroot" ] || die "$deb has no lib/modules/$kver"

    # Module name (with _ for -) -> file, for every module of the package.
    local -A modfile=()
    local f n
    while IFS= read -r f; do
        n=${f##*/}
        n=${n%%.ko*}
        modfile[${n//-/_}]=$f
    done < <(find "$mroot/kernel" -name '*.ko' -o -name '*.ko.xz' -o -name '*.ko.zst' -o -name '*.ko.gz')

    local stage=$TMP/kstage
    mkdir -p "$stage/modules"
    cp "$vmlinuz" "$stage/vmlinuz"
    extract_vmlinux "$vmlinuz" "$stage/vmlinux" || rm -f "$stage/vmlinux"
    echo "$kver" >"$stage/kernel.release"
    local -A seen=()
    local order=()
    add_module() {
        local name=${1//-/_} src dst d
        [ -z "${seen[$name]:-}" ] || return 0
        seen[$name]=1
        src=${modfile[$name]:-}
        if [ -z "$src" ]; then
            if grep -q -E "/${name//_/[-_]}\.ko" "$mroot/modules.builtin" 2>/dev/null; then
                msg "module $1 is built into $kver"
                return 0
            fi
            die "module '$1' not found in $deb (neither a .ko nor in modules.builtin)"
        fi
        dst=$stage/modules/$name.ko
        # busybox insmod reads plain .ko files only: decompress here.
        case "$src" in
        *.ko.xz) xz -dc "$src" >"$dst" || die "cannot decompress $src (install xz-utils)" ;;
        *.ko.zst) zstd -qdc "$src" >"$dst" || die "cannot decompress $src (install zstd)" ;;
        *.ko.gz) gzip -dc "$src" >"$dst" || die "cannot decompress $src" ;;
        *) cp "$src" "$dst" ;;
        esac
        for d in $(mod_depends "$dst"); do add_module "$d"; done
        order+=("$name")
    }
    for n in "${CAN_MODULES[@]}"; do add_module "$n"; done
    printf '%s\n' "${order[@]}" >"$stage/modules/order"
    echo "$want" >"$stage/.complete"
    rm -rf "$KDIR"
    mv "$stage" "$KDIR"
    rm -rf "$x"
    msg "kernel $kver cached in $KDIR ($((SECONDS - t0)) s; modules: ${order[*]})"
    if command -v flock >/dev/null 2>&1; then exec 9>&-; fi
}

# ---------------------------------------------------------------- initramfs
ROOT=$TMP/root
LIBS_FILE=$TMP/libs

# note_libs FILE...: adds the shared libraries and loader of the dynamically
# linked ELF files among FILEs to $LIBS_FILE; fails on a library ldd cannot find.
note_libs() {
    local f hdr elves=() out
    for f in "$@"; do
        [ -f "$f" ] || continue
        hdr=
        LC_ALL=C read -r -n 4 hdr <"$f" 2>/dev/null || true
        if [ "$hdr" = $'\x7fELF' ]; then elves+=("$f"); fi
    done
    [ ${#elves[@]} -gt 0 ] || return 0
    # One ldd for all (forks are slow here). Static ones say "not a dynamic
    # executable" and make ldd exit 1; that is fine.
    # (The first file twice: with two or more, ldd heads each list "FILE:".)
    out=$(ldd -- "${elves[@]}" "${elves[0]}" 2>&1 || true)
    if grep -q '=> not found' <<<"$out"; then
        msg "ERROR: these files need libraries this host does not have:"
        awk '/^[^\t].*:$/ { f = $0 } /=> not found/ { print "  " f " " $1 }' <<<"$out" >&2
        exit "$EXIT_HARNESS"
    fi
    awk '/^\t/ && $2 == "=>" && $3 ~ /^\// { print $3 } /^\t/ && $1 ~ /^\// { print $1 }' <<<"$out" >>"$LIBS_FILE"
}

# note_libs_cached FILE...: note_libs for host tools, whose libraries change
# only when the files do; the answer is kept in the cache (ldd on ~45 tools
# takes a second here).
note_libs_cached() {
    local key memo=$CACHE/hostlibs
    key=$(stat -L -c '%n %Y %s' -- "$@" | cksum)
    if [ -f "$memo" ] && [ "$(head -n 1 "$memo")" = "$key" ]; then
        tail -n +2 "$memo" >>"$LIBS_FILE"
        return 0
    fi
    local before
    before=$(wc -l <"$LIBS_FILE")
    note_libs "$@"
    if { echo "$key"; tail -n +$((before + 1)) "$LIBS_FILE"; } >"$memo.$$" 2>/dev/null; then
        mv -f "$memo.$$" "$memo" 2>/dev/null || true
    fi
    rm -f "$memo.$$"
}

put_host_file() { # SRC DEST-in-root
    mkdir -p "$(dirname "$ROOT$2")"
    cp -L -- "$1" "$ROOT$2"
}

quote() { # single-quoted for sh
    printf "'%s'" "$(printf '%s' "$1" | sed "s/'/'\\\\''/g")"
}

build_initramfs() {
    local d f t p
    mkdir -p "$ROOT"/{bin,sbin,usr/bin,usr/sbin,etc,proc,sys,dev,tmp,run,root,hil/bin,lib/modules}
    : >"$LIBS_FILE"

    # busybox; /init makes its applet links at boot (busybox --install -s,
    # which leaves the real tools copied below in place).
    cp /bin/busybox "$ROOT/bin/busybox"
    local applets
    applets=$(/bin/busybox --list-full)
    local have_bash='' tools=()
    for t in "${HOST_TOOLS[@]}"; do
        p=$(command -v "$t" 2>/dev/null) || continue
        [[ "$p" == /* ]] || continue
        # Where busybox has its applet of that name, else /usr/bin.
        d=$(grep -m 1 -E "(^|/)$t\$" <<<"$applets" || true)
        d=/${d:-usr/bin/$t}
        [ "$t" != bash ] || d=/bin/bash
        put_host_file "$p" "$d"
        tools+=("$p")
        [ "$t" != bash ] || have_bash=1
    done
    if [ -n "$have_bash" ]; then
        ln -sf bash "$ROOT/bin/sh"
    else
        msg "warning: no bash on this host; /bin/sh in the VM is busybox's, which runs its own 'ip' applet before PATH"
    fi
    local cantools=()
    if command -v dpkg >/dev/null 2>&1 && dpkg -L can-utils >/dev/null 2>&1; then
        while IFS= read -r p; do
            [ -f "$p" ] && [ -x "$p" ] && cantools+=("$p")
        done < <(dpkg -L can-utils | grep -E '^/usr/s?bin/[^/]+$')
    fi
    if [ ${#cantools[@]} -eq 0 ]; then
        for t in "${CAN_TOOLS_MIN[@]}"; do cantools+=("$(command -v "$t")"); done
    fi
    cp -L -- "${cantools[@]}" "$ROOT/usr/bin/"
    note_libs_cached "${tools[@]}" "${cantools[@]}"

    # The bench's files.
    for d in "${bin_dirs[@]+"${bin_dirs[@]}"}"; do
        cp -RL -- "$d/." "$ROOT/hil/bin/"
    done
    local i
    for i in "${!file_srcs[@]}"; do copy_to "${file_srcs[$i]}" "$ROOT" "${file_dests[$i]}"; done
    cp -L -- "$script" "$ROOT/hil/test.sh"
    chmod 755 "$ROOT/hil/test.sh"
    local elves=() where=("$ROOT/hil")
    for d in "${file_dests[@]+"${file_dests[@]}"}"; do where+=("$ROOT$d"); done
    while IFS= read -r -d '' f; do elves+=("$f"); done < <(find "${where[@]}" -type f -print0 2>/dev/null)
    note_libs "${elves[@]+"${elves[@]}"}"

    # pthread_cancel and friends dlopen libgcc_s at run time; ldd cannot see it.
    for p in /lib/x86_64-linux-gnu/libgcc_s.so.1 /usr/lib/x86_64-linux-gnu/libgcc_s.so.1; do
        if [ -f "$p" ]; then
            echo "$p" >>"$LIBS_FILE"
            break
        fi
    done
    local libdirs=()
    while IFS= read -r p; do
        put_host_file "$p" "$p"
        libdirs+=("$(dirname "$p")")
    done < <(sort -u "$LIBS_FILE")
    local ldpath
    ldpath=$(printf '%s\n' "${libdirs[@]+"${libdirs[@]}"}" | grep -v '^/lib64$' | sort -u | paste -sd: -)

    # Kernel modules.
    cp "$KDIR"/modules/*.ko "$ROOT/lib/modules/"
    local mods
    mods=$(paste -sd' ' "$KDIR/modules/order")

    cat >"$ROOT/etc/passwd" <<'EOF'
root:x:0:0:root:/root:/bin/sh
nobody:x:65534:65534:nobody:/nonexistent:/bin/false
EOF
    cat >"$ROOT/etc/group" <<'EOF'
root:x:0:
nogroup:x:65534:
EOF
    printf '127.0.0.1\tlocalhost\n::1\tlocalhost\n' >"$ROOT/etc/hosts"
    echo hilvm >"$ROOT/etc/hostname"

    # The command line, quoted for sh, in a file of its own (never inside the
    # generated /init, where quotes of the arguments could end its strings).
    local args="" a
    for a in "${script_args[@]+"${script_args[@]}"}"; do args="$args $(quote "$a")"; done
    printf '#!/bin/sh\nexec /hil/test.sh%s\n' "$args" >"$ROOT/hil/run"
    chmod 755 "$ROOT/hil/run"

    cat >"$ROOT/init" <<EOF
#!/bin/busybox sh
# canvm /init: generated by scripts/canvm.sh
export PATH=/hil/bin:/usr/local/bin:/usr/bin:/bin:/usr/sbin:/sbin
export HOME=/root TERM=dumb HIL_VM=1 HIL_BIN=/hil/bin HIL_ROOT=
export LD_LIBRARY_PATH=$ldpath
MARK='$MARKER'
fail() { echo "HILVM: \$*"; echo "HILVM-EXIT=125 \$MARK"; poweroff -f; sleep 10; }
/bin/busybox --install -s
mount -t proc proc /proc
mount -t sysfs sys /sys
mount -t devtmpfs dev /dev 2>/dev/null
mkdir -p /dev/shm /dev/pts
mount -t tmpfs -o mode=1777 tmpfs /tmp
mount -t tmpfs -o mode=1777 tmpfs /dev/shm
mount -t tmpfs -o mode=755 tmpfs /run
mount -t devpts devpts /dev/pts 2>/dev/null
hostname hilvm
modfail=
for m in $mods; do
    insmod /lib/modules/\$m.ko || modfail="\$modfail \$m"
done
if [ -n "\$modfail" ]; then
    echo "HILVM: insmod failed for:\$modfail; kernel log:"
    dmesg | tail -n 30
    fail "CAN modules did not load"
fi
/sbin/ip link set lo up || fail "ip link set lo up failed"
# LCM's UDP multicast stays on loopback: lo must take multicast and be the
# route for 224.0.0.0/4 (there is no other interface).
/sbin/ip link set lo multicast on
/sbin/ip route add 224.0.0.0/4 dev lo || fail "ip route add 224.0.0.0/4 dev lo failed"
/sbin/ip link add dev vcan0 type vcan || { dmesg | tail -n 20; fail "ip link add dev vcan0 type vcan failed"; }
/sbin/ip link set up vcan0 || fail "ip link set up vcan0 failed"
echo "HILVM: kernel \$(uname -r), vcan0 up, running /hil/test.sh"
cd /hil
/hil/run </dev/null
rc=\$?
echo "HILVM-EXIT=\$rc \$MARK"
poweroff -f
sleep 10
EOF
    chmod 755 "$ROOT/init"

    (cd "$ROOT" && find . -print0 | LC_ALL=C sort -z | cpio --null -o -H newc -R 0:0 --quiet) |
        gzip -1 >"$TMP/initrd.gz" || die "packing the initramfs with cpio/gzip failed"
}

# ---------------------------------------------------------------- vm
run_vm() {
    check_vm_host
    local t_start=$SECONDS kp
    # A cold cache (a CI machine's clean clone): as root, refresh the package lists
    # first, so that the kernel linux-image-amd64 names can be downloaded even when
    # the lists are missing or older than the archive.
    if [ "$(id -u)" -eq 0 ] && command -v apt-get >/dev/null 2>&1 &&
        ! ls "$CACHE"/linux-image-*/.complete >/dev/null 2>&1; then
        msg "no kernel cached yet: refreshing the package lists (apt-get update)"
        apt-get update -q >&2 || msg "warning: apt-get update failed; trying with the lists there are"
    fi
    kp=$(kernel_pkg)
    prepare_kernel "${kp% *}" "${kp#* }"
    MARKER="id=$(head -c 6 /dev/urandom | od -An -tx1 | tr -d ' \n')"
    build_initramfs
    local t_built=$SECONDS

    local accel=(-accel tcg)
    if [ -r /dev/kvm ] && [ -w /dev/kvm ]; then accel=(-accel kvm -cpu host); fi
    # The uncompressed vmlinux (PVH entry) when the cache has one, else vmlinuz.
    local kernel=$KDIR/vmlinuz
    [ ! -s "$KDIR/vmlinux" ] || kernel=$KDIR/vmlinux
    # -nodefaults -display none -serial stdio rather than -nographic: the
    # latter also shows SeaBIOS's screen, whose escape codes reset the terminal.
    local qemu=(qemu-system-x86_64 "${accel[@]}"
        -m "${CANVM_QEMU_MEM:-1024}" -smp "${CANVM_QEMU_SMP:-2}"
        -nodefaults -display none -serial stdio -no-reboot -pidfile "$TMP/qemu.pid"
        -kernel "$kernel" -initrd "$TMP/initrd.gz"
        -append "console=ttyS0 quiet loglevel=3 panic=-1 $KERNEL_TUNING${CANVM_APPEND:+ $CANVM_APPEND}")
    msg "booting $(cat "$KDIR/kernel.release") ($(basename "$kernel")) under qemu (${accel[1]}; initramfs $(($(stat -c %s "$TMP/initrd.gz") / 1024)) KiB, built in $((t_built - t_start)) s; timeout ${timeout_s} s)"

    local log=$TMP/console.log
    : >"$log"
    local t0
    t0=$(date +%s.%N)
    # qemu's console goes to a file, streamed from there; coreutils timeout
    # kills qemu at the deadline. stdin is /dev/null so qemu leaves the tty alone.
    # setpriv --pdeathsig: should this shell die without running its traps
    # (SIGKILL), timeout gets SIGTERM and passes it on to qemu.
    local guard=()
    if command -v setpriv >/dev/null 2>&1 && setpriv --pdeathsig TERM true 2>/dev/null; then
        guard=(setpriv --pdeathsig TERM)
    fi
    "${guard[@]+"${guard[@]}"}" timeout -k 3 "$timeout_s" "${qemu[@]}" </dev/null >"$log" 2>&1 &
    TIMEOUT_PID=$!
    # In the background too: bash runs a trap (Ctrl-C, TERM) only once the
    # foreground command is done, but interrupts "wait" at once. tail ends by
    # itself when timeout does (--pid).
    tail -n +1 -s 0.1 -f --pid="$TIMEOUT_PID" "$log" | tr -d '\r' &
    local tail_pid=$! qrc=0
    wait "$TIMEOUT_PID" || qrc=$?
    TIMEOUT_PID=
    wait "$tail_pid" || true
    local t1
    t1=$(date +%s.%N)
    local wall
    wall=$(awk -v a="$t0" -v b="$t1" 'BEGIN { printf "%.1f", b - a }')

    if [ "$qrc" -eq 124 ] || [ "$qrc" -eq 137 ]; then
        msg "ERROR: timeout: the VM did not finish within --timeout ${timeout_s} s; qemu was killed"
        exit "$EXIT_TIMEOUT"
    fi
    local line rc
    line=$(tr -d '\r' <"$log" | grep -a -E "^HILVM-EXIT=[0-9]+ $MARKER\$" | tail -n 1 || true)
    if [ -z "$line" ]; then
        msg "ERROR: the VM stopped (qemu status $qrc, after $wall s) without printing its HILVM-EXIT marker: the kernel panicked, /init failed or qemu could not start; console output above"
        exit "$EXIT_HARNESS"
    fi
    rc=${line#HILVM-EXIT=}
    rc=${rc%% *}
    if [ "$rc" = "$EXIT_HARNESS" ] && grep -a -q '^HILVM: ' "$log" && ! grep -a -q '^HILVM: kernel ' "$log"; then
        msg "ERROR: the VM's /init failed before running the script (see the HILVM: lines above)"
        exit "$EXIT_HARNESS"
    fi
    msg "script exited with status $rc in the VM (qemu ran $wall s; total $((SECONDS - t_start)) s)"
    exit "$rc"
}

# ---------------------------------------------------------------- main
if [ "$mode" = auto ]; then
    if can_native; then mode=native; else mode=vm; fi
    if [ "$mode" = native ]; then
        msg "--auto: this host can create vcan interfaces: running natively"
    else
        msg "--auto: this host cannot create a vcan interface: booting the VM"
    fi
fi
# Called plainly (not as "f || ...", which would switch off set -e inside);
# each ends with exit.
case "$mode" in
native) run_native ;;
vm) run_vm ;;
esac
