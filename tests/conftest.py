"""Fixtures shared by several test files (pytest finds them here without an import).

The command-line runner and the journal reader are plain functions in ``tests/fixtures/cli.py``
(``cli``, ``start``, ``journal``, ``wait_for_trials``), importable by module-level helpers and
fixtures alike; the recorded sessions below are fixtures (made once per worker).
"""

from __future__ import annotations

import json
import os
import resource
import subprocess
import time
from pathlib import Path

import pytest

from tests.fixtures.cli import _Launcher
from tests.fixtures.constructed_sessions import SMALL_RUN_ARGS, recorded_session


@pytest.fixture
def small_disk(tmp_path):
    """A 3 MB tmpfs (root only); skips with the reason elsewhere."""
    mnt = tmp_path / "disk"
    mnt.mkdir()
    if os.geteuid() != 0:
        pytest.skip("mounting a tmpfs needs root")
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=3m", "tmpfs", str(mnt)], capture_output=True, text=True)
    if r.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {r.stderr.strip()}")
    try:
        yield mnt
    finally:
        subprocess.run(["umount", "-l", str(mnt)], capture_output=True)


@pytest.fixture(scope="session")
def small_session(tmp_path_factory) -> Path:
    """A session recorded by ``touch-emotion run`` with the small protocol
    (``constructed_sessions.SMALL_RUN_ARGS``: misclassified and forced trials), once per worker;
    tests read it and never change it (copy it first)."""
    return recorded_session(tmp_path_factory.getbasetemp() / "te-sessions")


@pytest.fixture(scope="session")
def session_with_mistakes(tmp_path_factory) -> Path:
    """The small protocol with the simulated participant touching wrongly half the time (more
    misclassified trials to flag, open and report), once per worker; read-only like ``small_session``."""
    return recorded_session(
        tmp_path_factory.getbasetemp() / "te-sessions",
        name="with-mistakes",
        extra=SMALL_RUN_ARGS + ("--wrong-rate", "0.5"),
    )


#: The costliest tests or groups first (a test's node id up to its parameters, or a group name),
#: by their wall time (a group: its tests' sum) in a measured run (``TE_TESTS_CPU``, 2026-12-22
#: 16:29, 804 tests, load ~6; every unit of 9 s or more): with ``--dist loadgroup
#: --no-loadscope-reorder`` the workers take them first, so no long test or group starts last while
#: the other worker idles (test_sweep's and test_yarp's groups, not listed before, ran last). Only
#: the order depends on this list; what is not in it runs afterwards in collection order.
COSTLY_FIRST: tuple[str, ...] = (
    "tests/test_sweep.py",  # 70 s
    "tests/test_study.py",  # 62 s
    "tests/test_calibrate.py",  # 45 s
    "tests/test_faults.py",  # 41 s
    "tests/test_benchmarks.py::test_benchmark_runs_and_prints_its_figures",  # 41 s
    "tests/test_any_array.py",  # 40 s
    "tests/test_evaluate_folds_raw.py",  # 35 s
    "tests/test_recorded_windows_repeated.py",  # 22 s
    "tests/test_collect_commands.py",  # 21 s
    "tests/test_review.py::test_screenshot_renders_the_recording_headless",  # 20 s
    "tests/test_annotate.py",  # 20 s
    "tests/test_foxglove_live.py::test_the_live_server_delivers_skin_and_decision_messages_to_a_websocket_client",  # 20 s
    "tests/test_review.py::test_web_viewer_is_served_on_localhost_and_stops_on_sigterm",  # 19 s
    "tests/test_calibration.py::test_epi_through_the_generic_path_matches_the_dataset_evaluation",  # 19 s
    "tests/test_faults_records.py",  # 18 s
    "tests/test_faults.py::test_disk_full_mid_session_stops_with_the_resume_hint",  # 17 s
    "tests/test_experiment.py",  # 17 s
    "tests/test_launcher.py",  # 17 s
    "tests/test_yarp.py",  # 17 s
    "tests/test_collect_sources.py",  # 16 s
    "tests/test_lsl_markers.py::test_session_markers_and_skin_recorded_by_labrecorder_read_back",  # 16 s
    "tests/test_free_session.py::test_free_session_resumes_after_sigkill",  # 16 s
    "tests/test_calibration.py",  # 16 s
    "tests/test_faults.py::test_yarp_stream_dies_and_returns_and_the_session_goes_on",  # 15 s
    "tests/test_parallel.py::test_calibrate_searches_on_two_workers_equal_the_serial_run",  # 15 s
    "tests/test_collect.py::test_fit_participant_from_a_collection_then_run_and_collect_with_it",  # 15 s
    "tests/test_faults_study_start.py::test_one_participant_started_twice_at_once_gets_two_sessions_with_distinct_ids",  # 15 s
    "tests/test_collect.py::test_sigkill_mid_collect_then_resume_gives_exactly_the_remaining_touches",  # 15 s
    "tests/test_streamed_recordings.py::test_csv_import_is_streamed_with_the_same_recording",  # 15 s
    "tests/test_free_session.py::test_annotated_free_session_reports_the_simulated_truths_agreement",  # 15 s
    "tests/test_replay.py::test_a_whole_body_session_replayed_as_a_source_ends_every_trial_on_its_recorded_frame",  # 15 s
    "tests/test_participants.py::test_resumed_session_reproduces_the_uninterrupted_sessions_trials",  # 14 s
    "tests/test_adaptation_session.py::test_a_resumed_adapted_session_continues_from_the_recorded_state",  # 14 s
    "tests/test_sensation_auto_onset.py::test_auto_finds_the_light_touches_the_rules_onset_misses",  # 14 s
    "tests/test_review.py::test_screenshot_opens_at_the_first_flagged_trial",  # 14 s
    "tests/test_session_cli.py::test_sigint_leaves_a_valid_session_and_resume_runs_exactly_the_remaining_trials",  # 13 s
    "tests/test_calibration.py::test_grouped_cv_over_three_simulated_participants",  # 12 s
    "tests/test_lsl.py",  # 12 s
    "tests/test_lsl_markers.py::test_train_from_an_xdf_with_touch_markers_gives_the_model_of_the_import_file",  # 12 s
    "tests/test_many_features_session.py",  # 12 s
    "tests/test_lsl_session.py::test_collect_over_a_live_lsl_stream",  # 12 s
    "tests/test_recorded_labelled_runs.py",  # 11 s
    "tests/test_sensation_gate.py::test_cli_flags_learn_the_floor_from_idle_frames_and_carry_it_to_model_and_session",  # 11 s
    "tests/test_faults_study_start.py::test_two_plain_runs_of_one_pseudonym_in_the_same_second_both_record",  # 11 s
    "tests/test_free_session.py::test_free_session_over_a_live_lsl_stream",  # 11 s
    "tests/test_adaptation_evaluation.py::test_evaluate_from_recorded_sessions_with_adaptation",  # 11 s
    "tests/test_launcher.py::test_the_launcher_stops_with_its_worker_and_leaves_no_process",  # 11 s
    "tests/test_export.py",  # 11 s
    "tests/test_session_cli.py::test_sigterm_aborts_cleanly_and_resume_uses_the_recorded_model",  # 10 s
    "tests/test_epi_touch.py::test_cli_on_generated_data_writes_outputs_and_table",  # 9 s
    "tests/test_realistic_array.py::test_perception_benchmark_prints_per_group_figures_for_each_configuration",  # 9 s
    "tests/test_streamed_recordings.py::test_dumper_replay_memory_does_not_grow_with_the_log",  # 9 s
)
_SHARED_SCOPES = {"module", "class", "package"}


def _group_of(item) -> str | None:
    mark = item.get_closest_marker("xdist_group")
    return None if mark is None else str(mark.args[0] if mark.args else mark.kwargs.get("name"))


def pytest_collection_modifyitems(config, items):
    """Scheduling for ``--dist loadgroup`` (scripts/test.sh). A test that uses a module- or
    class-scoped fixture is grouped with its file, so that fixture is made once, on one worker (as
    ``--dist loadfile`` did); every other test is a unit of its own, so a file's slow independent
    tests spread over the workers. The costliest units go first (``COSTLY_FIRST``)."""
    for item in items:
        if _group_of(item) is None:
            info = getattr(item, "_fixtureinfo", None)
            defs = info.name2fixturedefs.values() if info is not None else ()
            if any(d.scope in _SHARED_SCOPES for seq in defs for d in seq):
                item.add_marker(pytest.mark.xdist_group(item.nodeid.split("::", 1)[0]))
    rank = {name: i for i, name in enumerate(COSTLY_FIRST)}

    def cost_rank(item) -> int:
        keys = (_group_of(item), item.nodeid.split("[", 1)[0], item.nodeid)
        return min((rank[k] for k in keys if k in rank), default=len(rank))

    items.sort(key=cost_rank)  # stable: the rest keeps collection order


#: ``TE_TESTS_CPU=<prefix>``: each worker appends one JSON line per test phase to
#: ``<prefix>.<worker>.jsonl``: wall seconds and CPU seconds (user + system) of the worker itself,
#: of the processes it reaped (``subprocess``), and of the commands its launcher ran (reported by the
#: launcher); ``python -m tests.fixtures.cpu_table <prefix>`` sums them per file. Off by default.
_CPU_LOG = os.environ.get("TE_TESTS_CPU")


def _cpu_now() -> tuple[float, float, float, float]:
    own, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return (
        time.perf_counter(),
        own.ru_utime + own.ru_stime,
        kids.ru_utime + kids.ru_stime,
        _Launcher.cpu_s,
    )


def _cpu_wrap(item, phase: str):
    before = _cpu_now()
    yield
    after = _cpu_now()
    wall, own, kids, launched = (a - b for a, b in zip(after, before))
    worker = os.environ.get("PYTEST_XDIST_WORKER", "main")
    with open(f"{_CPU_LOG}.{worker}.jsonl", "a") as f:
        f.write(
            json.dumps(
                {"id": item.nodeid, "phase": phase, "wall": wall, "own": own, "children": kids, "launched": launched}
            )
            + "\n"
        )


if _CPU_LOG:

    @pytest.hookimpl(hookwrapper=True)
    def pytest_runtest_setup(item):
        yield from _cpu_wrap(item, "setup")

    @pytest.hookimpl(hookwrapper=True)
    def pytest_runtest_call(item):
        yield from _cpu_wrap(item, "call")

    @pytest.hookimpl(hookwrapper=True)
    def pytest_runtest_teardown(item):
        yield from _cpu_wrap(item, "teardown")
