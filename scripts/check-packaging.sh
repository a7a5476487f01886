#!/usr/bin/env bash
# Packaging checks: shell scripts, the systemd unit, a staging install, and the sandbox's
# system-call filter against what the daemon really calls. No root needed except for the apt
# installs of the tools (shellcheck, strace; systemd-analyze comes with systemd).
#
#   scripts/check-packaging.sh               install missing tools, run every check
#   scripts/check-packaging.sh --no-prereqs  skip checks whose tool is missing instead
#
# Checks:
#   1. shellcheck on scripts/*.sh, .ci/run and the .deb maintainer scripts
#   2. systemd-analyze verify of packaging/quadposnet.service (ExecStart pointed at the built
#      binary, since /usr/bin/quadposnet does not exist here)
#   3. systemd-analyze security --offline: exposure score must stay <= 2.5
#   4. cargo test --test io packaging:: unit keys, Pi config, TOML snippets in docs/, and a staging
#      install-pi.sh --prefix run (tree, modes, idempotence, config kept, uninstall, purge)
#   5. a staging install driven from here, the installed config checked by the installed binary
#   6. strace of the native binary (check-config, replay of tests/data/*.tlog, and `run` for 3 s on
#      a UDP and a pseudo-terminal serial link once `run` exists): every system call it makes must
#      pass the unit's SystemCallFilter= (it would fail with EPERM under the unit otherwise). x86-64
#      syscall names; the aarch64 set is the same minus legacy calls (open, poll, ...).
#   7. as root: the real install (user, dialout, owners, modes, uninstall, purge) inside a private
#      mount namespace with throw-away overlays on /etc, /usr, /var (nothing reaches the host)
#   8. if scripts/build-deb.sh built a .deb: dpkg -i / --purge of it in the same kind of namespace
set -euo pipefail
cd "$(dirname "$0")/.."

prereqs=1
case "${1:-}" in
    --no-prereqs) prereqs=0 ;;
    "") ;;
    *)
        echo "check-packaging.sh: unknown option '$1'" >&2
        exit 2
        ;;
esac

say() { printf '== %s\n' "$*"; }
fail() {
    printf 'check-packaging.sh: FAIL: %s\n' "$*" >&2
    exit 1
}
UNIT=packaging/quadposnet.service

apt_updated=0
need() { # need TOOL PACKAGE: make TOOL available or return 1
    command -v "$1" >/dev/null 2>&1 && return 0
    [ "$prereqs" -eq 1 ] || return 1
    command -v apt-get >/dev/null 2>&1 || return 1
    local sudo=()
    [ "$(id -u)" -eq 0 ] || sudo=(sudo)
    if [ "$apt_updated" -eq 0 ]; then
        "${sudo[@]}" apt-get update -qq
        apt_updated=1
    fi
    "${sudo[@]}" env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "$2" >/dev/null
    command -v "$1" >/dev/null 2>&1
}

WORK=$(mktemp -d)
trap 'rm -rf "$WORK"' EXIT

# ---------------------------------------------------------------------------- 1. shellcheck
if need shellcheck shellcheck; then
    say "shellcheck ($(shellcheck --version | sed -n 's/^version: //p'))"
    shellcheck scripts/*.sh .ci/run
    shellcheck -s sh packaging/debian/postinst packaging/debian/postrm
else
    say "SKIP shellcheck (not installed)"
fi

# ---------------------------------------------------------------------------- the binary
say "cargo build (native, for the staging install and the syscall check)"
cargo build --locked --quiet --bin quadposnet
BIN=target/debug/quadposnet

# ---------------------------------------------------------------------------- 2./3. systemd-analyze
if need systemd-analyze systemd; then
    sed "s|^ExecStart=/usr/bin/quadposnet |ExecStart=$PWD/$BIN |" "$UNIT" >"$WORK/quadposnet.service"
    grep -q "^ExecStart=$PWD/$BIN run --config /etc/quadposnet/config.toml$" "$WORK/quadposnet.service" ||
        fail "ExecStart is not '/usr/bin/quadposnet run --config /etc/quadposnet/config.toml'"
    say "systemd-analyze verify $UNIT ($(systemd-analyze --version | head -1))"
    if ! out=$(systemd-analyze verify "$WORK/quadposnet.service" 2>&1); then
        printf '%s\n' "$out"
        fail "systemd-analyze verify"
    fi
    # Warnings are printed even with exit 0; treat any line about our unit as a failure.
    if printf '%s\n' "$out" | grep -q 'quadposnet.service'; then
        printf '%s\n' "$out"
        fail "systemd-analyze verify printed warnings for the unit"
    fi
    echo "   ok"
    say "systemd-analyze security --offline"
    score=$(systemd-analyze security --offline=true "$WORK/quadposnet.service" 2>/dev/null |
        sed -n 's/.*Overall exposure level for quadposnet.service: \([0-9.]*\).*/\1/p')
    [ -n "$score" ] || fail "no exposure score from systemd-analyze security"
    echo "   exposure $score (systemd scale 0 = locked down … 10 = unprotected; limit 2.5)"
    awk -v s="$score" 'BEGIN { exit !(s <= 2.5) }' || fail "exposure $score > 2.5"
else
    say "SKIP systemd-analyze (not installed)"
fi

# ---------------------------------------------------------------------------- 4. cargo test
say "cargo test --test io packaging::"
cargo test --locked --quiet --test io packaging::

# ---------------------------------------------------------------------------- 5. staging install
say "staging install (install-pi.sh --prefix)"
STAGE=$WORK/stage
before=$(ls -d /usr/bin/quadposnet /etc/quadposnet /etc/systemd/system/quadposnet.service /var/lib/quadposnet 2>/dev/null || true)
bash scripts/install-pi.sh --prefix "$STAGE" --bin "$BIN" --no-start | sed 's/^/   | /'
for f in usr/bin/quadposnet etc/quadposnet/config.toml etc/systemd/system/quadposnet.service \
    usr/share/doc/quadposnet/default.toml usr/share/doc/quadposnet/qgc-mavlink-actions.json \
    var/lib/quadposnet/tlogs; do
    [ -e "$STAGE/$f" ] || fail "staging tree lacks $f"
done
"$STAGE/usr/bin/quadposnet" --config "$STAGE/etc/quadposnet/config.toml" check-config >/dev/null ||
    fail "the staged binary rejects the staged config"
cmp -s "$STAGE/etc/systemd/system/quadposnet.service" "$UNIT" || fail "staged unit differs"
after=$(ls -d /usr/bin/quadposnet /etc/quadposnet /etc/systemd/system/quadposnet.service /var/lib/quadposnet 2>/dev/null || true)
[ "$before" = "$after" ] || fail "the staging install created files outside its root: $after"
! id quadposnet >/dev/null 2>&1 || [ -n "$before" ] || fail "the staging install created a user"
echo "   ok: $(find "$STAGE" -type f -o -type l | wc -l) files, nothing outside $STAGE"

# ---------------------------------------------------------------------------- 6. syscall filter
if need strace strace && command -v systemd-analyze >/dev/null 2>&1; then
    say "system calls vs the unit's SystemCallFilter="
    # Expand a filter group (and nested groups) into syscall names.
    expand() {
        systemd-analyze syscall-filter "$1" 2>/dev/null | awk '
            /^@/ { next }
            { gsub(/^[ \t]+/, ""); }
            /^#/ || $0 == "" { next }
            { print }'
    }
    expand_all() {
        local g todo=("$@") seen=" " out=""
        while [ "${#todo[@]}" -gt 0 ]; do
            g=${todo[0]}
            todo=("${todo[@]:1}")
            case "$seen" in *" $g "*) continue ;; esac
            seen="$seen$g "
            while read -r n; do
                if [ "${n#@}" != "$n" ]; then todo+=("$n"); else out="$out$n"$'\n'; fi
            done < <(expand "$g")
        done
        printf '%s' "$out" | sort -u
    }
    allow_groups=$(sed -n 's/^SystemCallFilter=\([^~].*\)/\1/p' "$UNIT" | tr ' ' '\n')
    deny_groups=$(sed -n 's/^SystemCallFilter=~\(.*\)/\1/p' "$UNIT" | tr ' ' '\n')
    # shellcheck disable=SC2086 # word splitting of the group lists is intended
    expand_all $allow_groups >"$WORK/allow"
    # shellcheck disable=SC2086
    expand_all $deny_groups >"$WORK/deny"
    comm -23 "$WORK/allow" "$WORK/deny" >"$WORK/allowed"
    [ -s "$WORK/allowed" ] || fail "could not expand the unit's SystemCallFilter="
    runs=("--config config/default.toml check-config"
        "--config packaging/config.pi.toml check-config")
    if "$BIN" --help | grep -q '^  replay'; then
        score=""
        "$BIN" replay --help | grep -q -- '--score-dir' && score="--score-dir $WORK/score"
        for t in tests/data/*.tlog; do
            [ -f "$t" ] && runs+=("--config config/default.toml replay $t $score")
        done
    fi
    : >"$WORK/called"
    : >"$WORK/procs"
    for r in "${runs[@]}"; do
        # shellcheck disable=SC2086 # $r is a word list on purpose
        strace -f -qq -o "$WORK/trace" -e trace=all "$BIN" $r >/dev/null 2>&1 || true
        sed -nE 's/^([0-9]+ +)?([a-z_0-9]+)\(.*/\2/p' "$WORK/trace" >>"$WORK/called"
        grep -ohE '"/proc/[^"]*"' "$WORK/trace" >>"$WORK/procs" || true
    done
    # The live daemon (once `run` exists): a few seconds on a UDP link and on a pseudo-terminal
    # serial link (open, termios ioctls), then SIGTERM, all under strace.
    if "$BIN" --help | grep -q '^  run ' && "$BIN" run --help 2>/dev/null | grep -q -- '--link'; then
        live_links=("udpin:127.0.0.1:14599")
        pty_pid=""
        if command -v python3 >/dev/null 2>&1; then
            python3 -c 'import os, pty, sys, time
m, s = pty.openpty()
print(os.ttyname(s), flush=True)
time.sleep(30)' >"$WORK/pty" &
            pty_pid=$!
            for _ in 1 2 3 4 5 6 7 8 9 10; do [ -s "$WORK/pty" ] && break; sleep 0.2; done
            [ -s "$WORK/pty" ] && live_links+=("serial:$(head -1 "$WORK/pty"):921600")
        fi
        for l in "${live_links[@]}"; do
            strace -f -qq -o "$WORK/trace" "$BIN" --config config/default.toml run --link "$l" \
                --no-record >/dev/null 2>&1 &
            st=$!
            feeder=""
            if [ "${l#udpin:}" != "$l" ] && python3 -c 'import pymavlink' 2>/dev/null; then
                # A fake ArduCopter: HEARTBEAT and RAW_IMU, so the daemon receives, detects the
                # vehicle and sends its stream requests (recv/send paths traced too).
                python3 - "${l##*:}" <<'PY' &
import socket, sys, time
from pymavlink.dialects.v20 import ardupilotmega as m
mav = m.MAVLink(None, srcSystem=1, srcComponent=1)
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
s.settimeout(0.001)
t0, n = time.time(), 0
while time.time() - t0 < 2.5:
    us = int((time.time() - t0) * 1e6)
    s.sendto(mav.raw_imu_encode(us, 0, 0, -1000, 0, 0, 0, 0, 0, 0).pack(mav), ("127.0.0.1", int(sys.argv[1])))
    if n % 20 == 0:
        s.sendto(mav.heartbeat_encode(2, 3, 81, 0, 3).pack(mav), ("127.0.0.1", int(sys.argv[1])))
    n += 1
    try:
        s.recv(512)
    except OSError:
        pass
    time.sleep(0.01)
PY
                feeder=$!
            fi
            sleep 3
            [ -z "$feeder" ] || wait "$feeder" 2>/dev/null || true
            child=$(pgrep -P "$st" | head -1 || true)
            [ -z "$child" ] || kill -TERM "$child" 2>/dev/null || true
            wait "$st" 2>/dev/null || true
            sed -nE 's/^([0-9]+ +)?([a-z_0-9]+)\(.*/\2/p' "$WORK/trace" >>"$WORK/called"
            grep -ohE '"/proc/[^"]*"' "$WORK/trace" >>"$WORK/procs" || true
            runs+=("run --link $l")
        done
        [ -z "$pty_pid" ] || kill "$pty_pid" 2>/dev/null || true
    else
        echo "   (no 'run' subcommand with --link in this build: live mode not traced yet)"
    fi
    sort -u "$WORK/called" -o "$WORK/called"
    # ProcSubset=pid / ProtectProc=invisible hide /proc beyond the process's own entries.
    procs=$(grep -vE '"/proc/(self|thread-self)(/|")' "$WORK/procs" | sort -u | tr '\n' ' ' || true)
    [ -z "$procs" ] || echo "   NOTE: opens under /proc hidden by ProcSubset=pid: $procs"
    # execve is the exec of the binary itself (systemd applies the filter before it).
    missing=$(comm -23 "$WORK/called" "$WORK/allowed" | grep -vx 'execve' || true)
    echo "   $(wc -l <"$WORK/called") distinct syscalls in ${#runs[@]} runs; allowed set $(wc -l <"$WORK/allowed")"
    if [ -n "$missing" ]; then
        printf '   not allowed by the unit: %s\n' "$(echo "$missing" | tr '\n' ' ')"
        fail "the daemon makes system calls the unit's filter forbids"
    fi
    echo "   ok"
else
    say "SKIP syscall check (strace or systemd-analyze missing)"
fi

# ---------------------------------------------------------------------------- 7. real install
# The real (non-staging) path: system user, dialout, ownership, modes, the service user reading
# its config and writing tlogs, idempotence, --uninstall --purge. Run as root inside a private
# mount namespace with throw-away overlays on /etc, /usr and /var, so nothing reaches this machine.
if [ "$(id -u)" -eq 0 ] && unshare -m --propagation private true 2>/dev/null &&
    grep -qw overlay /proc/filesystems && command -v runuser >/dev/null 2>&1; then
    say "real install in a throw-away mount namespace (overlays on /etc /usr /var)"
    cat >"$WORK/real.sh" <<'REAL'
set -euo pipefail
bin=$1
t=$(mktemp -d)
mount -t tmpfs tmpfs "$t"
for d in etc usr var; do
    mkdir -p "$t/$d.up" "$t/$d.work"
    mount -t overlay overlay -o "lowerdir=/$d,upperdir=$t/$d.up,workdir=$t/$d.work" "/$d"
done
check() { [ "$(stat -c '%U:%G %a' "$1")" = "$2" ] || { echo "   $1: $(stat -c '%U:%G %a' "$1"), want $2"; exit 1; }; }
bash scripts/install-pi.sh --bin "$bin" --no-start >/dev/null
id -nG quadposnet | tr ' ' '\n' | grep -qx dialout || { echo "   quadposnet not in dialout"; exit 1; }
[ "$(getent passwd quadposnet | cut -d: -f6,7)" = "/var/lib/quadposnet:/usr/sbin/nologin" ] || { echo "   bad home/shell"; exit 1; }
check /usr/bin/quadposnet "root:root 755"
check /etc/quadposnet/config.toml "root:quadposnet 640"
check /var/lib/quadposnet "quadposnet:quadposnet 750"
check /var/lib/quadposnet/tlogs "quadposnet:quadposnet 750"
check /etc/systemd/system/quadposnet.service "root:root 644"
runuser -u quadposnet -- /usr/bin/quadposnet --config /etc/quadposnet/config.toml check-config >/dev/null
runuser -u quadposnet -- touch /var/lib/quadposnet/tlogs/probe
bash scripts/install-pi.sh --bin "$bin" --no-start >/dev/null   # idempotent, user exists
bash scripts/install-pi.sh --uninstall >/dev/null
[ ! -e /usr/bin/quadposnet ] && [ -f /etc/quadposnet/config.toml ] && [ -f /var/lib/quadposnet/tlogs/probe ] || { echo "   uninstall removed too much or too little"; exit 1; }
bash scripts/install-pi.sh --uninstall --purge >/dev/null
! id quadposnet >/dev/null 2>&1 && [ ! -e /etc/quadposnet ] && [ ! -e /var/lib/quadposnet ] || { echo "   purge left something"; exit 1; }
echo "   ok: user quadposnet in dialout, owners and modes, service user reads config and writes tlogs, uninstall keeps config/tlogs, purge removes all"
REAL
    unshare -m --propagation private bash "$WORK/real.sh" "$BIN" || fail "real install in a namespace"
    ! id quadposnet >/dev/null 2>&1 || [ -n "$before" ] || fail "the namespace test leaked a user"
else
    say "SKIP real install test (needs root, unshare and overlayfs)"
fi

# ---------------------------------------------------------------------------- 8. the .deb
# If scripts/build-deb.sh has built one: install it with dpkg in the same kind of throw-away
# namespace (arm64 on this host: --force-architecture; nothing is executed from it), check the
# user, owners, modes, the enabled unit and the conffile, then purge.
deb=""
for f in target/debian/quadposnet_*_arm64.deb; do
    [ -f "$f" ] && { [ -z "$deb" ] || [ "$f" -nt "$deb" ]; } && deb=$f
done
if [ -n "$deb" ] && [ "$(id -u)" -eq 0 ] && command -v dpkg >/dev/null 2>&1 &&
    unshare -m --propagation private true 2>/dev/null; then
    say "dpkg install of $deb in a throw-away mount namespace"
    cat >"$WORK/deb.sh" <<'DEB'
set -euo pipefail
deb=$1
t=$(mktemp -d)
mount -t tmpfs tmpfs "$t"
for d in etc usr var; do
    mkdir -p "$t/$d.up" "$t/$d.work"
    mount -t overlay overlay -o "lowerdir=/$d,upperdir=$t/$d.up,workdir=$t/$d.work" "/$d"
done
check() { [ "$(stat -c '%U:%G %a' "$1")" = "$2" ] || { echo "   $1: $(stat -c '%U:%G %a' "$1"), want $2"; exit 1; }; }
dpkg --force-architecture --force-depends -i "$deb" >"$t/dpkg.log" 2>&1 || { cat "$t/dpkg.log"; exit 1; }
id -nG quadposnet | tr ' ' '\n' | grep -qx dialout || { echo "   quadposnet not in dialout"; exit 1; }
check /usr/bin/quadposnet "root:root 755"
check /etc/quadposnet/config.toml "root:quadposnet 640"
check /var/lib/quadposnet "quadposnet:quadposnet 750"
check /var/lib/quadposnet/tlogs "quadposnet:quadposnet 750"
[ -L /etc/systemd/system/multi-user.target.wants/quadposnet.service ] || { echo "   unit not enabled"; exit 1; }
unit=$(ls /usr/lib/systemd/system/quadposnet.service /lib/systemd/system/quadposnet.service 2>/dev/null | head -1)
cmp -s "$unit" packaging/quadposnet.service || { echo "   packaged unit differs"; exit 1; }
dpkg-query -W -f='${Conffiles}\n' quadposnet | grep -q /etc/quadposnet/config.toml || { echo "   config is not a conffile"; exit 1; }
dpkg --force-depends --purge quadposnet >/dev/null 2>&1
[ ! -e /usr/bin/quadposnet ] && [ ! -e /etc/quadposnet ] && [ ! -e /var/lib/quadposnet ] || { echo "   purge left files"; exit 1; }
echo "   ok: user in dialout, owners and modes, unit enabled (not started), config is a conffile, purge clean"
DEB
    unshare -m --propagation private bash "$WORK/deb.sh" "$deb" || fail "dpkg install of the .deb"
else
    say "SKIP .deb install test (no target/debian/*.deb: run scripts/build-deb.sh first)"
fi

say "packaging checks passed"
