#!/usr/bin/env bash
# Runs every cargo-fuzz target of fuzz/ for a fixed time each, one after the
# other, and prints the executions per target.
#
#   scripts/fuzz.sh [SECONDS] [TARGET...]     # default 60 s, every target
#   FUZZ_RUNS=1000000 scripts/fuzz.sh 0 plan_json   # a run count instead of a time
#   FUZZ_RUNS=1000000 scripts/fuzz.sh 300 ply       # whichever comes first
#   FUZZ_SEED=1 scripts/fuzz.sh 5                   # libFuzzer's random seed, fixed
#
# Toolchain: stable Rust with RUSTC_BOOTSTRAP=1 (cargo-fuzz passes nightly-only
# -Z flags for the sanitizer and the coverage instrumentation). Sanitizer:
# AddressSanitizer (cargo-fuzz's default); set FUZZ_SANITIZER=none to build
# without it (faster to build and run, finds panics and aborts only).
# The corpus grows in fuzz/corpus/TARGET (git-ignored); fuzz/seeds/TARGET holds
# the committed seed inputs and fuzz/regressions/TARGET the inputs of past
# findings (both replayed at the start of every run); crashes land in
# fuzz/artifacts/TARGET. FUZZ_LOG_DIR=DIR keeps each target's libFuzzer log
# as DIR/TARGET.log (otherwise only the summary is kept).
# Exit status: 0 when every target ran clean, 1 when any crashed or failed.
set -uo pipefail

cd "$(dirname "$0")/../fuzz"
SECONDS_PER_TARGET="${1:-60}"
shift || true
export RUSTC_BOOTSTRAP=1
SANITIZER="${FUZZ_SANITIZER:-address}"
# Cargo's own target dir for the fuzz crate (git-ignored), even when the
# caller exported CARGO_TARGET_DIR for the main workspace.
export CARGO_TARGET_DIR="$PWD/target"

if ! cargo fuzz --version >/dev/null 2>&1; then
    echo "cargo-fuzz is not installed; installing it from crates.io" >&2
    cargo install cargo-fuzz --locked || { echo "cannot install cargo-fuzz" >&2; exit 1; }
fi

if [ "$#" -gt 0 ]; then
    TARGETS=("$@")
else
    mapfile -t TARGETS < <(cargo fuzz list)
fi

dict_for() {
    case "$1" in
        plan_json|intrinsics_json|llm_reply|jsonlines_reply|seg_labels_json) echo "-dict=dicts/json.dict" ;;
        depth_png|mask_png|seg_mask_png) echo "-dict=dicts/png.dict" ;;
        *) echo "" ;;
    esac
}

echo "building ${#TARGETS[@]} fuzz targets (sanitizer: $SANITIZER)" >&2
cargo fuzz build -O --sanitizer "$SANITIZER" || { echo "fuzz build failed" >&2; exit 1; }

status=0
declare -A RESULT
for t in "${TARGETS[@]}"; do
    mkdir -p "corpus/$t" "seeds/$t"
    if [ -n "${FUZZ_RUNS:-}" ] && [ "$SECONDS_PER_TARGET" -gt 0 ]; then
        limit="-runs=$FUZZ_RUNS -max_total_time=$SECONDS_PER_TARGET"
    elif [ -n "${FUZZ_RUNS:-}" ]; then
        limit="-runs=$FUZZ_RUNS"
    else
        limit="-max_total_time=$SECONDS_PER_TARGET"
    fi
    [ -n "${FUZZ_SEED:-}" ] && limit="$limit -seed=$FUZZ_SEED"
    inputs=("corpus/$t" "seeds/$t")
    [ -d "regressions/$t" ] && inputs+=("regressions/$t")
    if [ -n "${FUZZ_LOG_DIR:-}" ]; then
        mkdir -p "$FUZZ_LOG_DIR"
        log="$FUZZ_LOG_DIR/$t.log"
    else
        log="$(mktemp)"
    fi
    # shellcheck disable=SC2046
    cargo fuzz run -O --sanitizer "$SANITIZER" "$t" "${inputs[@]}" -- \
        $limit -max_len=65536 -timeout=10 -rss_limit_mb=2048 -print_final_stats=1 $(dict_for "$t") \
        >"$log" 2>&1
    rc=$?
    done_line="$(grep -Eo 'Done [0-9]+ runs in [0-9]+ second' "$log" | tail -1)"
    runs="$(echo "$done_line" | grep -Eo 'Done [0-9]+' | grep -Eo '[0-9]+')"
    secs="$(echo "$done_line" | grep -Eo 'in [0-9]+' | grep -Eo '[0-9]+')"
    [ -z "$runs" ] && runs="$(grep -Eo 'stat::number_of_executed_units: *[0-9]+' "$log" | tail -1 | grep -Eo '[0-9]+$')"
    if [ "$rc" -eq 0 ]; then
        RESULT[$t]="ok      ${runs:-?} executions${secs:+ in $secs s}"
    else
        status=1
        artifact="$(grep -Eo 'artifacts/[^ ]+' "$log" | tail -1)"
        RESULT[$t]="FAILED  ${runs:-?} executions (exit $rc${artifact:+, fuzz/$artifact})"
        tail -40 "$log" >&2
    fi
    echo "$t: ${RESULT[$t]}" >&2
    [ -z "${FUZZ_LOG_DIR:-}" ] && rm -f "$log"
done

echo
echo "target                executions"
for t in "${TARGETS[@]}"; do
    printf '%-20s  %s\n' "$t" "${RESULT[$t]}"
done
exit "$status"
