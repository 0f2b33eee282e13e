#!/usr/bin/env bash
# The README's first command: build, then fly an engine-out landing end to
# end — mavlink-bridge's built-in Cessna behind an ArduPilot face and the
# masc daemon, talking MAVLink over loopback UDP. Extra arguments go to
# `masc demo` (see `masc demo --help`: --scenario, --params, --speedup, --svg).
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --workspace --locked
exec target/release/masc demo "$@"
