#!/usr/bin/env bash
# CI smoke run of the fuzz targets: builds fuzz/ and runs every target for a
# few seconds (default 5; argument 1 overrides), so a parser that panics on
# the seeds or on what the fuzzer finds in seconds fails CI.
#
# Budget: on 2 cores the build dominates. It uses the fuzz crate's own
# target dir (fuzz/target; cache it in CI to skip most of the build) and no
# sanitizer by default (FUZZ_SANITIZER=address to turn ASan on), which
# builds and runs faster and still catches every panic, overflow and abort.
# When cargo-fuzz cannot be installed (no network, no registry), the smoke
# run is skipped with a message and exit status 0: it is an extra check,
# not a build requirement.
set -uo pipefail

cd "$(dirname "$0")/.."
SECS="${1:-5}"
export RUSTC_BOOTSTRAP=1
export FUZZ_SANITIZER="${FUZZ_SANITIZER:-none}"
# A fixed seed, so a CI run replays the same mutations as the run before it
# (up to how many fit in the time): a finding fails every run, not one in
# ten, and is fixed, not re-rolled. Long hunts use scripts/fuzz.sh unseeded.
export FUZZ_SEED="${FUZZ_SEED:-1}"

if ! cargo fuzz --version >/dev/null 2>&1; then
    echo "fuzz-smoke: installing cargo-fuzz from crates.io" >&2
    if ! cargo install cargo-fuzz --locked >/dev/null 2>&1; then
        echo "fuzz-smoke: SKIPPED: cargo-fuzz is not installed and cannot be installed here" >&2
        exit 0
    fi
fi

start=$(date +%s)
scripts/fuzz.sh "$SECS"
rc=$?
echo "fuzz-smoke: $(( $(date +%s) - start )) s in all (build included)" >&2
exit "$rc"
