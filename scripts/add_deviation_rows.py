#!/usr/bin/env python3
"""Add (or bring up to date) rows of the rule table in a run's report, without re-running.

A report's "deviations" are the rows of docs/design/fidelity.md whose *differs* column names the
run's profile, stored in results.json when the run was made. A row added to the table later
(R37, the order within a step: an engine property every run had) is missing there. This copies
the named rows, as the table has them now and only if they name the run's profile, into each
DIR/results.json (in the table's id order, rows already there untouched), then rewrites
DIR/report.md from results.json, as ``kobot experiment --check DIR`` re-derives it.

    scripts/add_deviation_rows.py --row R37 experiments/results/thesis/thesis-profile ...

With ``--update`` a named row the report already has is replaced by the table's text of today:
for a row whose *wording* was brought up to date after the run while the rule the run used did
not change (R16 in the chapter-6 folders of thesis-code and thesis-cases: run with the multi-flag
form, copied while the row still described the one-flag form).

Only add or update rows that describe the code the run used; a row whose rule changed since is
not one.
Exit codes: 0 done, 2 bad input (one line naming the argument).
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path

from kobot.sim.derive import derive, raw_part
from kobot.sim.report import deviations_for, render_report


def _order(row_id: str) -> int:
    m = re.match(r"R(\d+)", row_id)
    return int(m.group(1)) if m else 10**6


def add_rows(directory: Path, wanted: list[str], update: bool = False) -> list[str]:
    """Add the wanted rows to DIR's results.json (with ``update``, also replace those it has by
    the table's text of today) and rewrite report.md; the ids added or changed."""
    path = directory / "results.json"
    try:
        stored = json.loads(path.read_text())
    except (FileNotFoundError, json.JSONDecodeError) as exc:
        raise ValueError(f"{directory}: no readable results.json ({exc})") from None
    have = {d["id"] for d in stored.get("deviations", [])}
    table = {d["id"]: d for d in deviations_for(stored["profile"])}
    added = [r for r in wanted if r not in have and r in table]
    kept = list(stored.get("deviations", []))
    if update:
        changed = [d["id"] for d in kept if d["id"] in wanted and d["id"] in table
                   and d != table[d["id"]]]
        kept = [table[d["id"]] if d["id"] in changed else d for d in kept]
        added = sorted(added + changed, key=_order)
    if added:
        rows = kept + [table[r] for r in added if r not in have]
        stored["deviations"] = sorted(rows, key=lambda d: _order(d["id"]))
        path.write_text(json.dumps(stored, indent=1) + "\n")
    rebuilt = derive(raw_part(stored))
    (directory / "report.md").write_text(
        render_report(dict(stored, settings=rebuilt["settings"], trend=rebuilt["trend"])))
    return added


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--row", action="append", required=True, help="rule-table id, e.g. R37 (repeat)")
    ap.add_argument("--update", action="store_true",
                    help="also replace named rows the report has by the table's text of today")
    ap.add_argument("dirs", nargs="+", type=Path, help="kobot experiment output folders")
    args = ap.parse_args(argv)
    for d in args.dirs:
        try:
            added = add_rows(d, args.row, update=args.update)
        except ValueError as exc:
            print(f"add_deviation_rows.py: {exc}", file=sys.stderr)
            return 2
        verb = "added or updated" if args.update else "added"
        print(f"{d}: {verb} {', '.join(added) or 'nothing'}; report.md rewritten")
    return 0


if __name__ == "__main__":
    sys.exit(main())
