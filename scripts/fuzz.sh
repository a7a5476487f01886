#!/usr/bin/env bash
# Fuzz the daemon's parsers and its input pipeline with cargo-fuzz (libFuzzer), each target for
# a bounded time or a number of executions, and print what each run reached.
#
# Usage: scripts/fuzz.sh [SECONDS_PER_TARGET] [TARGET...]   (default 60 s, every target)
# Targets: frame_decoder tlog_decoder engine_pipeline sidecar_parser config_parser
# Env:   FUZZ_RUNS=N       also stop each target after N executions (the campaigns in
#                          docs/robustness.md: FUZZ_RUNS=10000000); SECONDS 0 = no time limit
#        FUZZ_MAX_LEN      longest input, bytes (default 4096: a tlog seed piece, a config)
#        FUZZ_KEEP=1       new inputs go into the committed corpus fuzz/corpus/<target>
#                          (minimise it afterwards: cargo fuzz cmin); default: into
#                          target/fuzz-new/<target>, the committed corpus only read
#        FUZZ_SANITIZER    none|address (default none: safe Rust, and no sanitizer builds and
#                          runs much faster); FUZZ_JOBS (default 1)
# Needs nightly-only rustc flags; with a stable toolchain RUSTC_BOOTSTRAP=1 allows them.
# Seeds (when a target's corpus is empty): tests/data/*.tlog cut into 4 KiB pieces for the
# decoders, turned into records by scripts/fuzz_seeds.py for engine_pipeline, the shipped
# configurations and committed sidecars for the parsers. Crashes land in fuzz/artifacts/<t>/.
# Logs: target/fuzz-logs/<target>.log. One summary line per target at the end.
set -euo pipefail
secs="${1:-60}"
[ $# -gt 0 ] && shift
targets=("$@")
[ ${#targets[@]} -gt 0 ] || targets=(frame_decoder tlog_decoder engine_pipeline sidecar_parser config_parser)
sanitizer="${FUZZ_SANITIZER:-none}"
jobs="${FUZZ_JOBS:-1}"
cd "$(dirname "$0")/.."
command -v cargo-fuzz >/dev/null 2>&1 || cargo install cargo-fuzz --locked
export RUSTC_BOOTSTRAP=1
seed() {
    local t="$1" corpus="fuzz/corpus/$1"
    mkdir -p "$corpus"
    [ -z "$(ls -A "$corpus")" ] || return 0
    case "$t" in
        frame_decoder | tlog_decoder)
            for f in tests/data/*.tlog; do
                split -b 4096 -d -a 4 "$f" "$corpus/seed-$(basename "$f" .tlog)-"
            done ;;
        engine_pipeline) python3 scripts/fuzz_seeds.py "$corpus" tests/data/*.tlog ;;
        config_parser) cp config/default.toml "$corpus/seed-default.toml"
            cp packaging/config.pi.toml "$corpus/seed-pi.toml" ;;
        sidecar_parser) for f in models/cf-sh-s0.toml models/sitl-mh-heading-s0.toml; do
                cp "$f" "$corpus/seed-$(basename "$f")"
            done ;;
        *) echo "unknown target $t" >&2; exit 2 ;;
    esac
}
mkdir -p target/fuzz-logs
# build every target first, in one cargo run (shared dependencies): a build that fails (a full
# disk, a toolchain) is reported as such, not as a finding of the fuzzer
echo "== building fuzz targets: ${targets[*]} (sanitizer: $sanitizer)"
for t in "${targets[@]}"; do
    if ! cargo fuzz build --sanitizer "$sanitizer" "$t" >target/fuzz-logs/build.log 2>&1; then
        tail -n 20 target/fuzz-logs/build.log >&2
        echo "!! building fuzz target $t failed (not a fuzzer finding): see target/fuzz-logs/build.log" >&2
        exit 1
    fi
done
status=0
summary=()
for t in "${targets[@]}"; do
    seed "$t"
    if [ -n "${FUZZ_KEEP:-}" ]; then
        dirs=("fuzz/corpus/$t")
    else
        mkdir -p "target/fuzz-new/$t"
        dirs=("target/fuzz-new/$t" "fuzz/corpus/$t")
    fi
    limit=(-max_total_time="$secs")
    [ -z "${FUZZ_RUNS:-}" ] || limit+=(-runs="$FUZZ_RUNS")
    par=()
    if [ "$jobs" -gt 1 ]; then par=(-jobs="$jobs" -workers="$jobs"); fi
    echo "== fuzzing $t: ${limit[*]} (sanitizer: $sanitizer)"
    log="target/fuzz-logs/$t.log"
    start=$(date +%s)
    if ! cargo fuzz run --sanitizer "$sanitizer" "$t" "${dirs[@]}" -- \
        "${limit[@]}" -max_len="${FUZZ_MAX_LEN:-4096}" -print_final_stats=1 "${par[@]}" >"$log" 2>&1; then
        tail -n 40 "$log" >&2
        echo "!! $t found a failure: see fuzz/artifacts/$t/ and $log" >&2
        status=1
    fi
    end=$(date +%s)
    execs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$log" | tail -n 1)
    rate=$(sed -n 's/^stat::average_exec_per_sec: *//p' "$log" | tail -n 1)
    last=$(grep -E '^#[0-9]+' "$log" | tail -n 1 || true)
    cov=$(sed -n 's/.* cov: \([0-9]*\).*/\1/p' <<<"$last")
    ft=$(sed -n 's/.* ft: \([0-9]*\).*/\1/p' <<<"$last")
    units=$(find "fuzz/corpus/$t" -type f | wc -l)
    bytes=$(du -sb "fuzz/corpus/$t" | cut -f1)
    summary+=("$t: ${execs:-?} executions in $((end - start)) s (${rate:-?}/s), cov ${cov:-?}, ft ${ft:-?}, corpus fuzz/corpus/$t $units files $bytes bytes")
done
printf '%s\n' "${summary[@]}"
exit $status
