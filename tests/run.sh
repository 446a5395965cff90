#!/usr/bin/env bash
# The test command of the README: installs what the tests need, lints, type-checks, runs the
# fast suite and a bounded subset of the slow checks.  Used by .ci/run as it is.
set -euo pipefail
cd "$(dirname "$0")/.."

if [ -z "${VIRTUAL_ENV:-}" ]; then
  python3 -m venv .venv
  # shellcheck disable=SC1091
  . .venv/bin/activate
fi
python -m pip install -q --upgrade pip
python -m pip install -q -e ".[dev]"

python -c "import robotarium_agg, sys; print('robotarium-agg', robotarium_agg.__version__, 'on Python', sys.version.split()[0])"
ruff check robotarium_agg tests bench experiments hardware
mypy

export MPLBACKEND=Agg
# Byte-code caches on (some machines set PYTHONDONTWRITEBYTECODE): the package is compiled once
# here instead of in every pytest worker, and pytest keeps its rewritten test modules.
unset PYTHONDONTWRITEBYTECODE
python -m compileall -q robotarium_agg
# The default suite (slow tests and the testbed-venv tests excluded by their markers; .ci/run
# runs the testbed ones once it has built that venv), on both cores: a test file's tests
# stay on one worker (--dist loadfile), so module fixtures are computed once.
python -m pytest -m "not slow and not testbed" -q -n 2 --dist loadfile
# A bounded subset of the slow checks (the long rollouts behind the claims: the Fig. 7
# comparison, the study methods, ...), also on both cores; exit code 5 means none are
# selected, which is fine.
set +e
python -m pytest -m "slow and ci_slow" -q -n 2 --dist loadfile
rc=$?
set -e
if [ "$rc" -ne 0 ] && [ "$rc" -ne 5 ]; then
  exit "$rc"
fi
