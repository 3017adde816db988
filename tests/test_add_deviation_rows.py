"""scripts/add_deviation_rows.py: a rule-table row written after a run reaches its report without
re-running, and the report still re-derives exactly from results.json."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

from kobot.sim.experiment import check_dir

REPO = Path(__file__).resolve().parent.parent
SCRIPT = REPO / "scripts" / "add_deviation_rows.py"
RUN = REPO / "experiments" / "results" / "ablations"


def _without_r37(tmp_path: Path) -> Path:
    d = tmp_path / "run"
    shutil.copytree(RUN, d)
    stored = json.loads((d / "results.json").read_text())
    stored["deviations"] = [r for r in stored["deviations"] if r["id"] != "R37"]
    (d / "results.json").write_text(json.dumps(stored, indent=1) + "\n")
    return d


def test_a_row_added_to_the_table_after_a_run_is_added_to_its_report(tmp_path):
    d = _without_r37(tmp_path)
    assert check_dir(d) != []  # its report.md (with R37) no longer follows from results.json
    out = subprocess.run([sys.executable, str(SCRIPT), "--row", "R37", str(d)],
                         capture_output=True, text=True, check=True).stdout
    assert "added R37" in out
    ids = [r["id"] for r in json.loads((d / "results.json").read_text())["deviations"]]
    assert "R37" in ids and ids == sorted(ids, key=lambda i: int(i[1:]))
    report = (d / "report.md").read_text()
    assert "- R37 order within a step" in report
    assert check_dir(d) == []
    # a second time adds nothing and leaves the report as it is
    out = subprocess.run([sys.executable, str(SCRIPT), "--row", "R37", str(d)],
                         capture_output=True, text=True, check=True).stdout
    assert "added nothing" in out and (d / "report.md").read_text() == report


def test_a_folder_without_results_is_refused_in_one_line(tmp_path):
    proc = subprocess.run([sys.executable, str(SCRIPT), "--row", "R37", str(tmp_path)],
                          check=False, capture_output=True, text=True)
    assert proc.returncode == 2 and len(proc.stderr.strip().splitlines()) == 1
    assert "results.json" in proc.stderr


def test_a_row_reworded_after_a_run_is_brought_up_to_date_only_when_asked(tmp_path):
    d = tmp_path / "run"
    shutil.copytree(RUN, d)
    stored = json.loads((d / "results.json").read_text())
    row = next(r for r in stored["deviations"] if r["id"] == "R37")
    row["project"] = "the wording of an older rule table"
    (d / "results.json").write_text(json.dumps(stored, indent=1) + "\n")
    subprocess.run([sys.executable, str(SCRIPT), "--row", "R37", str(d)], check=True,
                   capture_output=True, text=True)
    assert "the wording of an older rule table" in (d / "report.md").read_text()  # kept
    out = subprocess.run([sys.executable, str(SCRIPT), "--update", "--row", "R37", str(d)],
                         capture_output=True, text=True, check=True).stdout
    assert "updated R37" in out
    report = (d / "report.md").read_text()
    assert "the wording of an older rule table" not in report and "- R37 order within a step" in report
    assert check_dir(d) == []
