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
# numba's kernels (the simulator's and the dense barrier's) compiled into numba's on-disk cache
# on the second core while ruff and mypy run on the first, so the pytest workers load them
# instead of each compiling them (about 14 s of a fresh clone's suite otherwise)
python - <<'WARM' &
import numpy as np
from robotarium_agg.baselines.barrier import SparseBarrier
from robotarium_agg.sim import numba_path
numba_path.warm_up()
g = np.mgrid[0:7, 0:7].reshape(2, -1) * 0.3 - 0.9
for kw in ({}, {"boundary": (-1.6, 1.6, -1.0, 1.0)}):
    SparseBarrier(solver="dense_active_set", backend="numba", v_max=0.2, **kw)(g, -0.2 * g)
WARM
warm=$!
ruff check robotarium_agg tests bench experiments hardware
mypy
wait "$warm" || echo "numba warm-up failed: the tests compile the kernels on first use"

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
