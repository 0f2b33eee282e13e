#!/usr/bin/env bash
# Runs every check CI runs: formatting, lints, and the whole test suite.
# Sets up what the tests need first: a Python virtual environment in .venv
# with pymavlink (the real MAVLink peer of the integration tests), jsbsim
# (the bridge's high-fidelity backend) and MAVProxy (between the bridge and
# the daemon, as sim_vehicle.py puts it).
set -euo pipefail
cd "$(dirname "$0")/.."

if ! .venv/bin/python -c "import pymavlink, jsbsim, MAVProxy" >/dev/null 2>&1; then
  echo "== setting up .venv with $(tr '\n' ' ' < tests/requirements.txt)"
  [ -x .venv/bin/python ] || python3 -m venv .venv
  .venv/bin/pip install --quiet --disable-pip-version-check -r tests/requirements.txt
fi

echo "== cargo fmt --check"
cargo fmt --all -- --check
echo "== cargo clippy"
cargo clippy --workspace --all-targets --locked -- -D warnings
# The systemd unit, where Debian's systemd package provides the verifier;
# checked against the binary just built (the installed path may not exist here).
if command -v systemd-analyze >/dev/null 2>&1; then
  echo "== systemd-analyze verify systemd/masc.service"
  unit_dir=$(mktemp -d)
  sed "s#/usr/local/bin/masc#$PWD/target/debug/masc#" systemd/masc.service > "$unit_dir/masc.service"
  [ -x target/debug/masc ] || cargo build --locked --bin masc
  systemd-analyze verify "$unit_dir/masc.service"
  rm -rf "$unit_dir"
fi

echo "== tests"
if cargo nextest --version >/dev/null 2>&1; then
  cargo nextest run --workspace --locked --no-fail-fast
else
  cargo test --workspace --locked --no-fail-fast
fi

