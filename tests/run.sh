#!/usr/bin/env bash
# Runs every test: the Rust unit and HTTP integration tests, then the real-browser test.
# On a fresh machine it installs what the browser test needs (Debian chromium, npm packages).
set -euo pipefail
cd "$(dirname "$0")/.."

echo "== cargo test (unit + HTTP integration)"
cargo test --release --no-fail-fast 2>&1

if [ -f tests/browser/package.json ]; then
  echo "== browser test (chromium + playwright-core)"
  if [ ! -x /usr/bin/chromium ]; then
    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null
  fi
  (cd tests/browser && { [ -d node_modules/playwright-core ] || npm ci --no-audit --no-fund --loglevel=error; })
  cargo build --release --quiet
  node --test tests/browser/
fi
