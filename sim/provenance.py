"""Which code made a result: the checkout's commit, for the records experiments write."""

from __future__ import annotations

import subprocess
from pathlib import Path

#: the repository holding this package when it runs from a checkout (an installed wheel has none)
CHECKOUT = Path(__file__).resolve().parents[1]


def project_commit(repo: Path = CHECKOUT) -> str | None:
    """The checkout's short commit, with '+changes' when tracked files differ from it; None when
    the code does not run from a git checkout (an installed wheel) or git is missing."""
    if not (repo / ".git").exists():
        return None
    try:
        head = subprocess.run(["git", "-C", str(repo), "rev-parse", "--short", "HEAD"],
                              capture_output=True, text=True, check=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(repo), "status", "--porcelain",
                                "--untracked-files=no"],
                               capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return None
    return head + ("+changes" if dirty else "")
