"""An experiment's record names the code that made it: the checkout's commit, marked when the
working tree differed from it, and nothing (not a guess) outside a checkout."""

from __future__ import annotations

import subprocess

from kobot.sim.provenance import project_commit


def _git(repo, *args):
    subprocess.run(["git", "-C", str(repo), *args], check=True, capture_output=True)


def test_a_clean_checkout_gives_its_commit_and_an_edited_one_says_so(tmp_path):
    _git(tmp_path, "init", "-q")
    (tmp_path / "f.txt").write_text("one\n")
    _git(tmp_path, "add", "f.txt")
    _git(tmp_path, "-c", "user.name=t", "-c", "user.email=t@t", "commit", "-q", "-m", "x")
    head = subprocess.run(["git", "-C", str(tmp_path), "rev-parse", "--short", "HEAD"],
                          capture_output=True, text=True, check=True).stdout.strip()
    assert project_commit(tmp_path) == head
    (tmp_path / "f.txt").write_text("two\n")
    assert project_commit(tmp_path) == head + "+changes"


def test_outside_a_checkout_there_is_no_commit(tmp_path):
    assert project_commit(tmp_path) is None
