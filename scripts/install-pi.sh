#!/usr/bin/env bash
# Install (or remove) quadposnet as a systemd service on a Raspberry Pi (or any systemd Linux).
#
#   sudo scripts/install-pi.sh                  install from this checkout, enable + start the unit
#   sudo scripts/install-pi.sh --no-start       install and enable, do not start now
#   scripts/install-pi.sh --prefix /tmp/stage   stage the whole tree under /tmp/stage (no root,
#                                               no user, no systemctl: nothing outside the dir)
#   sudo scripts/install-pi.sh --uninstall      stop, disable, remove program files
#   sudo scripts/install-pi.sh --uninstall --purge   ... and config, tlogs and the user too
#
# Options:
#   --prefix DIR, or DESTDIR=DIR   install root (default /). Anything but / is a staging install.
#   --bin FILE                     the binary (default: the aarch64 cross build, or the native
#                                  release build when this machine is aarch64)
#   --model NAME                   which models/NAME.onnx becomes default.onnx (default: chosen by
#                                  metadata, scripts/default-model.sh: the ArduPilot RAW_IMU model
#                                  models/DEFAULT names)
#   --no-start                     enable the unit but do not (re)start it
#   --uninstall [--purge]          see above
#
# What goes where (relative to the install root):
#   usr/bin/quadposnet                          the daemon
#   usr/share/quadposnet/models/                models/*.onnx, their .toml sidecars and .onnx.sha256;
#                                               default.onnx (+ .toml, .onnx.sha256) link to one
#   usr/share/doc/quadposnet/                   guides (docs/*.md), default.toml with every key,
#                                               the QGroundControl actions file
#   etc/quadposnet/config.toml                  from packaging/config.pi.toml, only if absent
#                                               (otherwise the new one is written as config.toml.new)
#   etc/systemd/system/quadposnet.service       the unit (packaging/quadposnet.service)
#   var/lib/quadposnet/tlogs/                   session recordings, owned by the service user
# System user: quadposnet (system account, no login, member of dialout for the serial port).
set -euo pipefail

SRC=$(cd "$(dirname "$0")/.." && pwd)
ARGS="$*"
ROOT=${DESTDIR:-/}
BIN=""
MODEL=""
START=1
MODE=install
PURGE=0
SVC_USER=quadposnet
UNIT=quadposnet.service

die() {
    printf 'install-pi.sh: %s\n' "$*" >&2
    exit 1
}
say() { printf '== %s\n' "$*"; }
note() { printf '   %s\n' "$*"; }

while [ $# -gt 0 ]; do
    case "$1" in
        --prefix)
            [ $# -ge 2 ] || die "--prefix needs a directory"
            ROOT=$2
            shift 2
            ;;
        --prefix=*)
            ROOT=${1#--prefix=}
            shift
            ;;
        --bin)
            [ $# -ge 2 ] || die "--bin needs a file"
            BIN=$2
            shift 2
            ;;
        --model)
            [ $# -ge 2 ] || die "--model needs a name (models/NAME.onnx)"
            MODEL=$2
            shift 2
            ;;
        --no-start)
            START=0
            shift
            ;;
        --uninstall)
            MODE=uninstall
            shift
            ;;
        --purge)
            PURGE=1
            shift
            ;;
        -h | --help)
            awk 'NR > 1 && /^#/ { sub(/^# ?/, ""); print; next } NR > 1 { exit }' "$0"
            exit 0
            ;;
        *) die "unknown option '$1' (try --help)" ;;
    esac
done
[ "$PURGE" -eq 0 ] || [ "$MODE" = uninstall ] || die "--purge only goes with --uninstall"

[ -n "$ROOT" ] || die "empty install root"
case "${ROOT%/}" in
    /usr | /usr/local | /opt | /etc | /var)
        die "--prefix/DESTDIR is the install root (files go to ROOT/usr/bin, ROOT/etc, ...); use / for a system install" ;;
esac
ROOT=${ROOT%/}
STAGING=1
if [ -z "$ROOT" ]; then
    STAGING=0 # ROOT was "/"
else
    mkdir -p "$ROOT"
    ROOT=$(cd "$ROOT" && pwd)
    [ "$ROOT" != / ] || { ROOT="" && STAGING=0; }
fi
# $ROOT is "" for a real install and an absolute directory for a staging install.

BINDIR=$ROOT/usr/bin
SHAREDIR=$ROOT/usr/share/quadposnet
MODELDIR=$SHAREDIR/models
DOCDIR=$ROOT/usr/share/doc/quadposnet
ETCDIR=$ROOT/etc/quadposnet
UNITDIR=$ROOT/etc/systemd/system
STATEDIR=$ROOT/var/lib/quadposnet

if [ "$STAGING" -eq 0 ] && [ "$(id -u)" -ne 0 ]; then
    die "a system install needs root: sudo $0 $ARGS (or stage it with --prefix DIR)"
fi

have_systemd() { [ "$STAGING" -eq 0 ] && [ -d /run/systemd/system ] && command -v systemctl >/dev/null 2>&1; }

# ---------------------------------------------------------------------------- uninstall
if [ "$MODE" = uninstall ]; then
    say "uninstalling quadposnet from ${ROOT:-/}"
    if have_systemd; then
        systemctl disable --now "$UNIT" 2>/dev/null || true
    fi
    rm -f "$UNITDIR/$UNIT" "$BINDIR/quadposnet"
    rm -rf "$SHAREDIR" "$DOCDIR"
    if have_systemd; then
        systemctl daemon-reload
        systemctl reset-failed "$UNIT" 2>/dev/null || true
    fi
    if [ "$PURGE" -eq 1 ]; then
        rm -rf "$ETCDIR" "$STATEDIR"
        if [ "$STAGING" -eq 0 ] && id "$SVC_USER" >/dev/null 2>&1; then
            userdel "$SVC_USER" 2>/dev/null || note "could not delete user $SVC_USER"
        fi
        note "removed config, tlogs and user"
    else
        note "kept $ETCDIR (config) and $STATEDIR (tlogs); --purge removes them and the user"
    fi
    exit 0
fi

# ---------------------------------------------------------------------------- the binary
elf_machine() { od -An -tx1 -j18 -N2 "$1" 2>/dev/null | tr -d ' \n'; }
host_machine() {
    case "$(uname -m)" in
        aarch64 | arm64) echo b700 ;;
        x86_64 | amd64) echo 3e00 ;;
        *) echo unknown ;;
    esac
}
if [ -z "$BIN" ]; then
    cross=$SRC/target/aarch64-unknown-linux-gnu/release/quadposnet
    native=$SRC/target/release/quadposnet
    if [ "$(host_machine)" = b700 ] && [ -x "$native" ]; then
        BIN=$native
    elif [ -x "$cross" ]; then
        BIN=$cross
    elif [ -x "$native" ]; then
        BIN=$native
    else
        die "no binary: run scripts/build-pi.sh (cross build) or cargo build --release, or pass --bin FILE"
    fi
fi
if [ ! -f "$BIN" ] || [ ! -x "$BIN" ]; then die "$BIN is not an executable file"; fi
machine=$(elf_machine "$BIN")
case "$machine" in
    b700) arch=aarch64 ;;
    3e00) arch=x86_64 ;;
    *) arch="unknown ELF machine '$machine'" ;;
esac
if [ "$machine" != "$(host_machine)" ]; then
    if [ "$STAGING" -eq 0 ]; then
        die "$BIN is $arch, this machine is $(uname -m): copy the checkout (or the binary) to the Pi"
    fi
    note "staging a $arch binary on $(uname -m)"
fi

[ -f "$SRC/packaging/$UNIT" ] || die "missing $SRC/packaging/$UNIT"
[ -f "$SRC/packaging/config.pi.toml" ] || die "missing $SRC/packaging/config.pi.toml"

say "installing quadposnet into ${ROOT:-/}$([ "$STAGING" -eq 1 ] && echo ' (staging: no user, no systemctl)')"

# ---------------------------------------------------------------------------- system user
if [ "$STAGING" -eq 0 ]; then
    getent group dialout >/dev/null || groupadd --system dialout
    if id "$SVC_USER" >/dev/null 2>&1; then
        id -nG "$SVC_USER" | tr ' ' '\n' | grep -qx dialout || usermod -aG dialout "$SVC_USER"
        note "user $SVC_USER exists ($(id "$SVC_USER"))"
    else
        useradd --system --user-group --groups dialout --no-create-home \
            --home-dir /var/lib/quadposnet --shell /usr/sbin/nologin \
            --comment "quadposnet daemon" "$SVC_USER"
        note "created system user $SVC_USER ($(id "$SVC_USER"))"
    fi
fi

# ---------------------------------------------------------------------------- files
install -d -m 0755 "$BINDIR" "$MODELDIR" "$DOCDIR" "$UNITDIR"
install -m 0755 "$BIN" "$BINDIR/quadposnet.tmp"
mv -f "$BINDIR/quadposnet.tmp" "$BINDIR/quadposnet" # atomic replace of a running binary
note "binary: $BINDIR/quadposnet ($arch, $(stat -c %s "$BIN") bytes)"

# Models: every committed models/*.onnx with its .toml sidecar; default.onnx -> the chosen one.
shopt -s nullglob
models=("$SRC"/models/*.onnx)
shopt -u nullglob
default_model=""
if [ "${#models[@]}" -gt 0 ]; then
    # Remove models from an older install that are no longer shipped (the directory is ours).
    find "$MODELDIR" -mindepth 1 -maxdepth 1 \( -name '*.onnx' -o -name '*.toml' -o -name '*.onnx.sha256' \) -delete
    for m in "${models[@]}"; do
        base=$(basename "$m" .onnx)
        [ "$base" != default ] || continue
        install -m 0644 "$m" "$MODELDIR/"
        # The metadata sidecar (NAME.toml) and the checksum (NAME.onnx.sha256) travel with it.
        for extra in "${m%.onnx}.toml" "$m.sha256"; do
            [ ! -f "$extra" ] || install -m 0644 "$extra" "$MODELDIR/"
        done
    done
    # by metadata: trained on ArduPilot's RAW_IMU stream (models/DEFAULT names which)
    default_model=$(bash "$SRC/scripts/default-model.sh" "$SRC/models")
    if [ -n "$MODEL" ]; then
        [ -f "$MODELDIR/$MODEL.onnx" ] || die "--model $MODEL: no models/$MODEL.onnx"
        default_model=$MODEL
    fi
fi
if [ -n "$default_model" ]; then
    for ext in onnx toml onnx.sha256; do
        if [ -f "$MODELDIR/$default_model.$ext" ]; then
            ln -sfn "$default_model.$ext" "$MODELDIR/default.$ext"
        else
            rm -f "$MODELDIR/default.$ext"
        fi
    done
    note "models: ${#models[@]} in $MODELDIR, default.onnx -> $default_model.onnx"
else
    [ -z "$MODEL" ] || die "--model $MODEL: this checkout has no models/*.onnx"
    note "WARNING: no models/*.onnx in this checkout: the daemon will track but cannot dead-reckon"
fi

# Docs.
for d in "$SRC"/docs/*.md "$SRC/README.md"; do
    [ ! -f "$d" ] || install -m 0644 "$d" "$DOCDIR/"
done
install -m 0644 "$SRC/config/default.toml" "$DOCDIR/default.toml"
install -m 0644 "$SRC/packaging/config.pi.toml" "$DOCDIR/config.pi.toml"
install -m 0644 "$SRC/packaging/ground-station/qgc-mavlink-actions.json" "$DOCDIR/qgc-mavlink-actions.json"

# Config: never overwrite the operator's file.
install -d -m 0755 "$ETCDIR"
new_cfg=$(mktemp)
trap 'rm -f "$new_cfg"' EXIT
cp "$SRC/packaging/config.pi.toml" "$new_cfg"
if [ -z "$default_model" ]; then
    # No model shipped: an empty path (tracking only) instead of a file that does not exist.
    sed -i 's|^path = "/usr/share/quadposnet/models/default.onnx"|path = ""|' "$new_cfg"
fi
cfg_group=root
[ "$STAGING" -eq 1 ] || cfg_group=$SVC_USER
if [ -f "$ETCDIR/config.toml" ]; then
    if cmp -s "$new_cfg" "$ETCDIR/config.toml"; then
        note "config: $ETCDIR/config.toml unchanged"
        rm -f "$ETCDIR/config.toml.new"
    else
        install -m 0640 "$new_cfg" "$ETCDIR/config.toml.new"
        note "config: kept your $ETCDIR/config.toml; the shipped one is config.toml.new"
    fi
else
    install -m 0640 "$new_cfg" "$ETCDIR/config.toml"
    note "config: $ETCDIR/config.toml (edit [link] address for your wiring)"
fi
if [ "$STAGING" -eq 0 ]; then
    chown "root:$cfg_group" "$ETCDIR/config.toml"
    [ ! -f "$ETCDIR/config.toml.new" ] || chown "root:$cfg_group" "$ETCDIR/config.toml.new"
fi

# State directory (systemd's StateDirectory= would create it too; this also fixes ownership).
install -d -m 0750 "$STATEDIR" "$STATEDIR/tlogs"
if [ "$STAGING" -eq 0 ]; then
    chown "$SVC_USER:$SVC_USER" "$STATEDIR" "$STATEDIR/tlogs"
fi

# Unit.
install -m 0644 "$SRC/packaging/$UNIT" "$UNITDIR/$UNIT"
note "unit: $UNITDIR/$UNIT"

# ---------------------------------------------------------------------------- checks
# The installed binary reads the installed config (only if it runs on this machine).
if [ "$machine" = "$(host_machine)" ]; then
    if out=$("$BINDIR/quadposnet" --config "$ETCDIR/config.toml" check-config 2>&1); then
        note "check-config: $ETCDIR/config.toml is valid"
    else
        printf '%s\n' "$out" >&2
        die "the installed config does not validate (fix $ETCDIR/config.toml)"
    fi
fi

if [ "$STAGING" -eq 0 ]; then
    link=$(sed -n 's/^address *= *"\(serial:\)\{0,1\}\([^":]*\).*/\2/p' "$ETCDIR/config.toml" | head -1)
    for f in /boot/firmware/cmdline.txt /boot/cmdline.txt; do
        [ -f "$f" ] || continue
        if grep -Eq 'console=(serial0|ttyAMA0|ttyS0)' "$f"; then
            note "WARNING: $f has a serial console on the UART; disable it:"
            note "         sudo raspi-config nonint do_serial_cons 1   (or raspi-config > Interface > Serial)"
        fi
        break
    done
    if [ -n "$link" ] && [ "${link#/dev/}" != "$link" ] && [ ! -e "$link" ]; then
        note "NOTE: $link does not exist yet (docs/wiring.md: enable the UART, reboot)"
    fi
fi

# ---------------------------------------------------------------------------- systemd
if have_systemd; then
    systemctl daemon-reload
    systemctl enable "$UNIT" >/dev/null 2>&1
    note "enabled $UNIT (starts at boot)"
    if [ "$START" -eq 1 ]; then
        systemctl restart "$UNIT"
        note "started: journalctl -u quadposnet -f"
    else
        note "not started (--no-start): sudo systemctl start quadposnet"
    fi
elif [ "$STAGING" -eq 0 ]; then
    note "systemd is not running here: enable later with sudo systemctl enable --now $UNIT"
fi
say "done"
