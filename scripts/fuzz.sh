#!/usr/bin/env bash
# Bench command (not part of the tests): runs every cargo-fuzz target for a
# bounded time and prints its executions and what it found.
#
#   scripts/fuzz.sh [seconds per target, default 300] [target ...]
#
# Each run starts from the corpus the last one kept (fuzz/corpora/<target>
# .tar.xz, minimised with `cargo fuzz cmin`) and keeps its own the same way,
# so hours of fuzzing add up across runs.
# cargo-fuzz needs nightly compiler flags; the machine has only stable, so
# RUSTC_BOOTSTRAP=1 lets stable take them. New corpus entries go to
# target/fuzz-work/<target> (not the repo: fuzz/corpus stays a small, curated
# seed set); crashes land in fuzz/artifacts/<target>/. Every crash found is
# copied to fuzz/regressions/<target>/ and fixed: tests/fuzz_corpus.rs
# replays the seeds and the regressions on every test run.
set -euo pipefail
cd "$(dirname "$0")/.."
seconds=${1:-300}
shift || true
targets=("$@")
[ ${#targets[@]} -gt 0 ] || targets=(frames params_file scenario_file planner_input)
export RUSTC_BOOTSTRAP=1
command -v cargo-fuzz >/dev/null || cargo install cargo-fuzz --locked
(cd fuzz && cargo fuzz build -O)
for t in "${targets[@]}"; do
  case $t in
    frames) max_len=16384 ;;   # ~500 frames: long enough for a failure's lead-up
    planner_input) max_len=96 ;; # twelve f64
    *) max_len=8192 ;;
  esac
  work=target/fuzz-work/$t
  mkdir -p "$work" "fuzz/artifacts/$t"
  kept=fuzz/corpora/$t.tar.xz
  if [ -f "$kept" ] && [ -z "$(ls -A "$work")" ]; then
    tar -xJf "$kept" -C "$work"
  fi
  log=target/fuzz-work/$t.log
  set +e
  (cd fuzz && cargo fuzz run -O "$t" "../$work" "corpus/$t" -- \
      -max_total_time="$seconds" -max_len="$max_len" -timeout=20 \
      -print_final_stats=1 -artifact_prefix="artifacts/$t/") >"$log" 2>&1
  rc=$?
  set -e
  execs=$(grep -o 'stat::number_of_executed_units: *[0-9]*' "$log" | grep -o '[0-9]*$' || echo "?")
  rate=$(grep -o 'stat::average_exec_per_sec: *[0-9]*' "$log" | grep -o '[0-9]*$' || echo "?")
  cov=$(grep -o 'cov: [0-9]*' "$log" | tail -1 || true)
  crashes=$(find "fuzz/artifacts/$t" -type f | wc -l)
  # Keep the corpus, minimised (in place): the inputs that reach all the
  # coverage found.
  (cd fuzz && cargo fuzz cmin -O "$t" "../$work" -- -max_len="$max_len") >>"$log" 2>&1 || true
  if [ -n "$(ls -A "$work")" ]; then
    mkdir -p fuzz/corpora
    tar -cJf "$kept" -C "$work" .
  fi
  echo "$t: ${seconds} s, ${execs} executions (${rate}/s), ${cov}, corpus $(find "$work" -type f | wc -l) entries, exit ${rc}, crash files ${crashes}"
done
