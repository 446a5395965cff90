"""Test-suite configuration.

Hypothesis explores new random examples on every local run; under CI (``CI`` set, as the CI
runner does) it is derandomized, so a landing is judged on the same examples every time and a
rare counterexample found locally is investigated, not met by chance in CI.
"""

from __future__ import annotations

import os

import pytest
from hypothesis import settings

settings.register_profile("ci", derandomize=True, print_blob=True, deadline=None)
settings.register_profile("dev", print_blob=True, deadline=None)
settings.load_profile("ci" if os.environ.get("CI") else "dev")


# ---- the default suite's budget ------------------------------------------------------------
#: Cases of parametrized (or long) tests that run in CI's slow subset (``-m "slow and
#: ci_slow"``, also run by tests/run.sh) instead of the default suite, which has a 90 s budget
#: on a 2-core machine.  Each test keeps at least one case in the default suite, except the
#: three whole tests at the end (a plotting regression and two long reads of cut-short runs).
#: A listed id that its file no longer collects is a usage error, so the list cannot go stale.
CI_SLOW_CASES = frozenset({
    "tests/test_animation.py::test_blitted_frames_are_pixel_equal_to_full_redraws[_overlapping_log]",
    "tests/test_barrier_dense.py::test_exact_solvers_equal_components_on_dense_scene[interior_point]",
    "tests/test_barrier_dense.py::test_exact_solvers_equal_components_on_dense_scene[ldl_interior_point]",
    "tests/test_barrier_dense_kernel.py::test_compiled_equals_numpy_and_interior_point_along_a_trajectory[50-kw0]",
    "tests/test_barrier_dense_kernel.py::test_compiled_equals_numpy_and_interior_point_along_a_trajectory[50-kw1]",
    "tests/test_barrier_dense_kernel.py::test_compiled_equals_numpy_and_interior_point_along_a_trajectory[10-kw2]",
    "tests/test_cli.py::test_signal_mid_run_keeps_partial_results[SIGINT]",
    "tests/test_fastpath.py::test_adapter_fast_equals_reference[obstacles]",
    "tests/test_fastpath.py::test_adapter_fast_equals_reference[path_markers]",
    "tests/test_fastpath.py::test_fused_sensor_equals_reference_on_random_states[none]",
    "tests/test_fastpath.py::test_fused_sensor_equals_reference_on_random_states[walls]",
    "tests/test_fastpath.py::test_fused_sensor_equals_reference_on_random_states[triangle+walls]",
    "tests/test_fastpath.py::test_policy_fast_equals_reference[kw1]",
    "tests/test_fastpath.py::test_policy_fast_equals_reference[kw2]",
    "tests/test_fastpath.py::test_policy_fast_equals_reference[kw4]",
    "tests/test_numba_path.py::test_whole_compiled_runs_are_bit_identical[spawn]",
    "tests/test_reference_runs.py::test_recorded_rps_run_is_reproduced[experiment_barrier]",
    "tests/test_robustness_study.py::test_neighbour_lists_give_the_per_step_tree_runs_bit_for_bit[dead-0.1-paper]",
    "tests/test_robustness_study.py::test_neighbour_lists_give_the_per_step_tree_runs_bit_for_bit[flip_all-0.1-ours_confirmed]",
    "tests/test_robustness_study.py::test_neighbour_lists_give_the_per_step_tree_runs_bit_for_bit[latency-5.0-ours]",
    "tests/test_robustness_study.py::test_same_seed_same_row_and_faults_change_the_run[actuation-0.3]",
    "tests/test_robustness_study.py::test_same_seed_same_row_and_faults_change_the_run[dead-0.3]",
    "tests/test_robustness_study.py::test_same_seed_same_row_and_faults_change_the_run[pose_position-0.5]",
    "tests/test_robustness_study.py::test_same_seed_same_row_and_faults_change_the_run[speed_spread-0.5]",
    "tests/test_submissions.py::test_generated_tight_loop_is_the_adapter_with_the_tight_law[obstacles-9-6.0]",
    # whole tests
    "tests/test_robustness_study.py::test_curves_keep_one_colour_per_method_and_a_legend_of_all",
    "tests/test_numba_path.py::test_compiled_runs_where_a_piece_does_not_apply",
    "tests/test_preflight.py::test_returned_reads_what_a_cut_short_run_left",
})


@pytest.hookimpl(tryfirst=True)   # before the -m selection
def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    seen = {item.nodeid for item in items}
    files = {nodeid.split("::")[0] for nodeid in seen}
    stale = sorted(c for c in CI_SLOW_CASES if c.split("::")[0] in files and c not in seen
                   and _whole_file_collected(config, c.split("::")[0]))
    if stale:
        raise pytest.UsageError(f"tests/conftest.py CI_SLOW_CASES: not collected: {stale}")
    for item in items:
        if item.nodeid in CI_SLOW_CASES:
            item.add_marker(pytest.mark.slow)
            item.add_marker(pytest.mark.ci_slow)


def _whole_file_collected(config: pytest.Config, path: str) -> bool:
    """True when the command named no narrower selection than the file (no ``::`` or ``-k``),
    so that every case of the file is collected and a missing listed id really is stale."""
    if config.getoption("keyword"):
        return False
    return not any("::" in str(a) for a in config.args)
