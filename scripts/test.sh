#!/usr/bin/env bash
# Set up everything the test suite needs on a fresh machine, then run it.
# Used as is by the README and by .ci/run.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
[ -x .venv/bin/python ] || "$PY" -m venv .venv
.venv/bin/python -m pip install -q --disable-pip-version-check -e '.[test]'

# System packages the real-component tests use; each test skips with its reason where one is absent.
#   libace-7.0.8         runtime of the real YARP 3.5.0 build in <shared>/wheels (live-source tests)
#   chromium             headless browser that opens the exported HTML report
#   mesa-vulkan-drivers  software Vulkan for the headless Rerun viewer screenshot
#   xvfb                 a virtual X display, so the native viewer (`review` without --web) is tested too
APT_NEEDED=()
for pkg in libace-7.0.8 chromium mesa-vulkan-drivers xvfb; do
  dpkg -s "$pkg" >/dev/null 2>&1 || APT_NEEDED+=("$pkg")
done
if [ "${#APT_NEEDED[@]}" -gt 0 ] && [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
  echo "installing system packages: ${APT_NEEDED[*]}" >&2
  { apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${APT_NEEDED[@]}" >/dev/null; } \
    || echo "warning: could not install ${APT_NEEDED[*]}; the tests that need them will skip" >&2
fi

# Real YARP 3.5.0 (official build, Python bindings and tools) for the live-source tests, from the
# shared folder (../shared, beside the main checkout for a worktree, or $TOUCH_EMOTION_SHARED).
SHARED=$(.venv/bin/python tests/fixtures/shared_data.py)
WHEEL=$(ls "$SHARED"/wheels/yarp_middleware-*.whl 2>/dev/null | head -n 1 || true)
if [ -n "$WHEEL" ] && ! .venv/bin/python -c 'import yarp' 2>/dev/null; then
  .venv/bin/python -m pip install -q --disable-pip-version-check --no-deps "$WHEEL" \
    || echo "warning: could not install $WHEEL; the YARP tests will skip" >&2
fi
.venv/bin/rerun analytics disable >/dev/null 2>&1 || true

# Lint and format first (pyproject [tool.ruff]): a lint error or an unformatted file fails the run before any test.
.venv/bin/ruff check . || { echo "ruff check failed (see above)" >&2; exit 1; }
.venv/bin/ruff format --check . || { echo "ruff format: files not formatted (run .venv/bin/ruff format .)" >&2; exit 1; }
# Types next (pyproject [tool.mypy]: perception/ and recorder/): a type error fails the run too.
.venv/bin/python -m mypy || { echo "mypy failed (see above)" >&2; exit 1; }

set +e
# One worker per core and one more (pytest-xdist): with one per core a quarter of the cores' time went
# unused while tests waited on real-time streams, servers and subprocesses (2 cores, idle: 2 workers
# 6 min 10 s at 152 % CPU, 3 workers 5 min 42 s at 182 %; README Performance), --dist loadgroup with the groups of tests/conftest.py: a test
# using a module-scoped fixture (a recorded session, a study) runs on one worker with the rest of its
# file, so the fixture is made once; every other test is scheduled alone, so slow independent tests
# spread over the workers; --no-loadscope-reorder keeps the costliest first (conftest COSTLY_FIRST).
# Every test is xdist-safe: its own tmp_path, free ports, its own yarpserver and LSL stream names.
# TEST_WORKERS=N sets the workers (0 runs serially).
WORKERS=${TEST_WORKERS:-$(( $(nproc) + 1 ))}
.venv/bin/python -m pytest -n "$WORKERS" --dist loadgroup --no-loadscope-reorder --durations=15 "$@"
rc=$?
set -e
[ "$rc" = 5 ] && { echo "pytest collected no tests" >&2; exit 1; }
exit "$rc"
