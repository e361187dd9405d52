#!/usr/bin/env bash
# Installs the servo binaries, configuration, systemd units and udev rules on the deployment PC.
# Run from the workspace root as root after `cargo build --release`:  deploy/install.sh
set -euo pipefail
cd "$(dirname "$0")/.."
id servo >/dev/null 2>&1 || useradd --system --home-dir /var/lib/servo --shell /usr/sbin/nologin servo
for b in servo servo-camera servo-vision servo-control; do
  install -m 0755 "target/release/$b" /usr/local/bin/
done
install -d /etc/servo
[ -e /etc/servo/servo.toml ] || target/release/servo config default > /etc/servo/servo.toml
install -m 0644 deploy/servo.target deploy/servo-camera.service deploy/servo-vision.service deploy/servo-control.service /etc/systemd/system/
install -m 0644 deploy/99-servo.rules /etc/udev/rules.d/
udevadm control --reload && udevadm trigger || true
systemctl daemon-reload
echo "installed; edit /etc/servo/servo.toml (link.port, camera), then: servo rt-check --config /etc/servo/servo.toml"
