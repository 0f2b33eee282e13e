#!/usr/bin/env bash
# Installs MASC as a systemd service: the binary, the unit, and the parameter
# files (existing ones in /etc/masc are kept). Run as root from the checkout:
#   cargo build --release && sudo systemd/install.sh
# Then edit /etc/masc/masc.toml (link.connect, planner.aircraft, sites) and
#   sudo systemctl enable --now masc
set -euo pipefail
cd "$(dirname "$0")/.."
PREFIX=${PREFIX:-/usr/local}
ETC=${ETC:-/etc/masc}

[ -x target/release/masc ] || { echo "build first: cargo build --release" >&2; exit 1; }
id masc >/dev/null 2>&1 || useradd --system --no-create-home --shell /usr/sbin/nologin --groups dialout masc
install -D -m 0755 target/release/masc "$PREFIX/bin/masc"
install -D -m 0644 systemd/masc.service /etc/systemd/system/masc.service
install -D -m 0644 README.md "$PREFIX/share/doc/masc/README.md"
install -d -m 0755 "$ETC" "$ETC/aircraft" "$ETC/sites"
for f in params/*.toml params/aircraft/*.toml params/sites/*.toml; do
  dest="$ETC/${f#params/}"
  if [ -e "$dest" ]; then echo "kept $dest"; else install -m 0644 "$f" "$dest"; echo "installed $dest"; fi
done
install -d -m 0750 -o masc -g masc /var/log/masc
systemctl daemon-reload
echo "installed; check with: masc check --params $ETC/masc.toml"
