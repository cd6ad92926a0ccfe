#!/bin/sh
# The live scope in a real browser during real bench runs: tests/scope/test_scope.mjs,
# with Debian's chromium driven by playwright-core from npm (make installs it into
# build/npm; no browser is downloaded). About a minute.
B=${HIL_BUILD:-build}
missing=""
command -v node >/dev/null 2>&1 || missing="node (Debian: apt-get install nodejs npm)"
[ -x /usr/bin/chromium ] || missing="$missing /usr/bin/chromium (apt-get install chromium)"
[ -d "$B/npm/node_modules/playwright-core" ] || missing="$missing $B/npm/node_modules/playwright-core (run make: npm ci)"
if [ -n "$missing" ]; then
    echo "not ok - the scope test needs: $missing"
    echo "0 passed, 1 failed"
    exit 1
fi
exec node tests/scope/test_scope.mjs
