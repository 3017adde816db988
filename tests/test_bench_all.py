"""`kobot bench all`: the speed record's figures come from the commands a user runs."""

from __future__ import annotations

import subprocess
import sys

import pytest

from kobot.cli import bench_all


def test_the_full_stack_figure_is_a_real_emulated_run_with_its_process_start():
    fs = bench_all.full_stack(2, 20.0)
    assert fs["cycles_ok"] == 2 * 200          # every 10 Hz cycle of both robots went through
    assert fs["wall_s"] > 0 and fs["cpu_s"] > 0
    # the factor is virtual time over the measured wall time (both figures are rounded for the
    # record, so compare within their rounding)
    assert fs["realtime_factor"] == pytest.approx(20.0 / fs["wall_s"], rel=0.02, abs=0.1)


def test_a_record_row_names_the_versions_and_the_load():
    rec = {"versions": {"kobot": "0.1.0", "commit": "abc1234", "python": "3.11.7",
                        "numba": "0.58.1"},
           "sim_robot_steps_per_s": 16_500_000, "full_stack_4x600_realtime_factor": 117.0,
           "full_stack_4x600_cpu_realtime_factor": 120.0,
           "full_stack_20x300_realtime_factor": 26.0, "full_stack_20x300_cpu_realtime_factor": 27.0,
           "demo_s": None, "load_average_before": [0.5, 0, 0], "load_average_after": [1.9, 0, 0]}
    row = bench_all.table_row(rec)
    assert row.startswith("| 0.1.0 (abc1234) | 16.5 M | 117x (120x CPU) | 26x (27x CPU) | - s |")
    assert "0.5 / 1.9" in row and "numba 0.58.1" in row


def test_a_bad_worker_count_is_one_line_and_exit_status_2():
    out = subprocess.run([sys.executable, "-m", "kobot.cli.main", "bench", "all", "--workers", "0"],
                         capture_output=True, text=True, check=False)
    assert out.returncode == 2
    assert out.stderr.strip() == "kobot bench all: --workers must be >= 1"


def test_the_first_output_is_timed_apart_from_the_whole_run():
    """The demo's "first output within 10 s" is the time to its first line, not to its end."""
    code = "import time; print('first', flush=True); time.sleep(0.5); print('last')"
    wall_s, cpu_s, first_s = bench_all._timed_lines([sys.executable, "-c", code])
    assert first_s is not None and cpu_s > 0
    assert wall_s - first_s >= 0.45  # the half second between the two lines is not in it
    with pytest.raises(RuntimeError, match="exited with 3"):
        bench_all._timed_lines([sys.executable, "-c", "import sys; sys.exit(3)"])
