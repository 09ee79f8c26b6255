#!/usr/bin/env bash
# Set up everything the test suite needs on a fresh machine, then run it.
# Used as is by the README and by .ci/run.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
[ -x .venv/bin/python ] || "$PY" -m venv .venv
.venv/bin/python -m pip install -q --disable-pip-version-check -e '.[test]'

# Real YARP 3.5.0 (../shared/wheels) for the live-source tests; they skip with a reason where absent.
WHEEL=$(ls ../shared/wheels/yarp_middleware-*.whl 2>/dev/null | head -n 1 || true)
if [ -n "$WHEEL" ] && ! .venv/bin/python -c 'import yarp' 2>/dev/null; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
    dpkg -s libace-7.0.8 >/dev/null 2>&1 || { apt-get update -qq && apt-get install -y -qq libace-7.0.8 >/dev/null; } || true
  fi
  .venv/bin/python -m pip install -q --disable-pip-version-check --no-deps "$WHEEL" || true
fi
.venv/bin/rerun analytics disable >/dev/null 2>&1 || true

set +e
.venv/bin/python -m pytest "$@"
rc=$?
set -e
[ "$rc" = 5 ] && { echo "pytest collected no tests" >&2; exit 1; }
exit "$rc"
