#!/usr/bin/env bash
# Build quadposnet_VERSION_arm64.deb for the Raspberry Pi from the cross-built binary, with
# cargo-deb (`[package.metadata.deb]` in Cargo.toml). Same layout as scripts/install-pi.sh:
#   /usr/bin/quadposnet, /etc/quadposnet/config.toml (a conffile), /usr/share/quadposnet/models/,
#   /usr/share/doc/quadposnet/, the unit in /lib/systemd/system (enabled, not started), and a
#   postinst that creates the quadposnet system user in dialout and /var/lib/quadposnet.
#
#   scripts/build-deb.sh                 cross-build if needed (scripts/build-pi.sh --no-smoke), package
#   scripts/build-deb.sh --no-prereqs    do not install cargo-deb / the cross toolchain
#
# Output: target/debian/quadposnet_*_arm64.deb
# On the Pi: sudo apt install ./quadposnet_*_arm64.deb
set -euo pipefail
cd "$(dirname "$0")/.."

TARGET=aarch64-unknown-linux-gnu
prereqs=1
case "${1:-}" in
    --no-prereqs) prereqs=0 ;;
    "") ;;
    *)
        echo "build-deb.sh: unknown option '$1'" >&2
        exit 2
        ;;
esac
die() {
    printf 'build-deb.sh: %s\n' "$*" >&2
    exit 1
}

if ! cargo deb --version >/dev/null 2>&1; then
    [ "$prereqs" -eq 1 ] || die "cargo-deb missing: cargo install cargo-deb --locked"
    echo "== cargo install cargo-deb --locked"
    nice -n 10 cargo install cargo-deb --locked
fi

BIN=target/$TARGET/release/quadposnet
if [ ! -x "$BIN" ]; then
    if [ "$prereqs" -eq 1 ]; then bash scripts/build-pi.sh --no-smoke; else bash scripts/build-pi.sh --no-prereqs --no-smoke; fi
fi

# Models: cargo-deb takes a fixed asset list, so stage what this checkout has (plus the
# default.* copies install-pi.sh would link) in one directory that is never empty.
STAGE=target/deb-models
rm -rf "$STAGE"
mkdir -p "$STAGE"
shopt -s nullglob
models=(models/*.onnx)
shopt -u nullglob
default=""
for m in "${models[@]}"; do
    base=$(basename "$m" .onnx)
    [ "$base" != default ] || continue
    for f in "$m" "${m%.onnx}.toml" "$m.sha256"; do
        [ ! -f "$f" ] || cp "$f" "$STAGE/"
    done
done
# by metadata, as install-pi.sh: trained on ArduPilot's RAW_IMU stream (models/DEFAULT names which)
default=$(bash scripts/default-model.sh models)
if [ -n "$default" ]; then
    for ext in onnx toml onnx.sha256; do
        [ ! -f "$STAGE/$default.$ext" ] || cp "$STAGE/$default.$ext" "$STAGE/default.$ext"
    done
    echo "== models: ${#models[@]}, default = $default"
else
    echo "No model was committed when this package was built; set [model] path in" >"$STAGE/README"
    echo "/etc/quadposnet/config.toml to your own (docs/train-your-vehicle.md)." >>"$STAGE/README"
    echo "== models: none in this checkout (the package's config names default.onnx: set [model] path)"
fi

echo "== cargo deb --target $TARGET --no-build"
out=$(cargo deb --target "$TARGET" --no-build --no-strip 2>&1) || {
    printf '%s\n' "$out"
    die "cargo deb failed"
}
deb=$(printf '%s\n' "$out" | tail -1)
[ -f "$deb" ] || die "no .deb produced: $out"
echo "== $deb ($(stat -c %s "$deb") bytes)"
dpkg-deb --field "$deb" Package Version Architecture Depends | sed 's/^/   /'
dpkg-deb --contents "$deb" | awk '{ print "   " $1, $2, $6, $7, $8 }'
