#!/usr/bin/env bash
# Runs every test: the Rust unit and HTTP integration tests, then the real-browser test.
# On a fresh machine it installs what the tests need: pandas and statsmodels (PyPI), R with
# lme4 (Debian) for the analysis scripts, Debian chromium and the npm packages for the browser.
set -euo pipefail
cd "$(dirname "$0")/.."

# Debian's package lists are refreshed once, and only when something must be installed.
apt_updated=""
apt_install() {
  [ -n "$apt_updated" ] || { apt-get update -qq; apt_updated=1; }
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "$@" >/dev/null
}

# The analysis scripts shipped with the exports are run by the HTTP tests (tests/api/scripts.rs).
if ! python3 -c "import pandas, scipy, statsmodels" 2>/dev/null; then
  echo "== installing pandas and statsmodels (PyPI) for the analysis-script test"
  python3 -m pip install --quiet --disable-pip-version-check pandas scipy statsmodels
fi
# The exported data package is checked by the Frictionless reference validator (tests/api/exports.rs).
if ! command -v frictionless >/dev/null 2>&1; then
  echo "== installing frictionless (PyPI) for the data-package test"
  python3 -m pip install --quiet --disable-pip-version-check frictionless
fi
if ! Rscript -e 'library(lme4); library(jsonlite)' >/dev/null 2>&1; then
  echo "== installing R with lme4 (Debian) for the analysis-script test"
  apt_install r-base-core r-cran-lme4 r-cran-jsonlite
fi

echo "== cargo fmt --check, cargo clippy --all-targets -- -D warnings"
cargo fmt --check
cargo clippy --release --all-targets --quiet -- -D warnings

echo "== cargo test (unit + HTTP integration)"
cargo test --release --no-fail-fast 2>&1

if [ -f tests/browser/package.json ]; then
  echo "== browser test (chromium + playwright-core)"
  if [ ! -x /usr/bin/chromium ]; then
    apt_install chromium
  fi
  (cd tests/browser && { [ -d node_modules/playwright-core ] || npm ci --no-audit --no-fund --loglevel=error; })
  cargo build --release --quiet
  node --test tests/browser/
fi
