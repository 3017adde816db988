"""Help that tells the truth: each command shows the defaults it uses, in units and readable
numbers, and `kobot --help` starts without numpy or numba."""

from __future__ import annotations

import argparse
import re
import subprocess
import sys

import pytest

from kobot.cli.main import build_parser
from kobot.controller.behaviours.params import BehaviourParams


def _help(*argv: str) -> str:
    proc = subprocess.run([sys.executable, "-m", "kobot.cli", *argv, "--help"],
                          capture_output=True, text=True, timeout=120, check=True)
    return proc.stdout


def _option_help(text: str, option: str) -> str:
    """The help paragraph of ``option`` (argparse wraps it over several lines)."""
    m = re.search(rf"^  {re.escape(option)}\b(.*?)(?=^  -|\Z)", text, re.DOTALL | re.MULTILINE)
    assert m, f"{option} not in help"
    return " ".join(m.group(1).split())


def test_kobot_help_imports_neither_numpy_nor_numba():
    proc = subprocess.run([sys.executable, "-X", "importtime", "-m", "kobot.cli", "--help"],
                          capture_output=True, text=True, timeout=120, check=True)
    imported = {line.split("|")[-1].strip().split(".")[0]
                for line in proc.stderr.splitlines() if line.startswith("import time:")}
    assert "kobot" in imported  # the measurement saw our imports at all
    assert "numpy" not in imported
    assert "numba" not in imported
    assert "usage: kobot" in proc.stdout


def test_run_help_shows_the_robots_defaults_in_units():
    text = _help("run")
    robot = BehaviourParams.for_robot()
    assert robot.cue_threshold == 50  # what `kobot run` really starts from
    assert "default 50" in _option_help(text, "--cue-threshold")
    assert "1.571 rad (90°)" in _option_help(text, "--turn-min-rad")
    assert "default cyclic" in _option_help(text, "--epsilon-schedule")
    assert "36°, 90°, 144°" in _option_help(text, "--action-angles-rad")
    assert "1, 1.4 m" in _option_help(text, "--action-lengths-m")
    assert "0.12 m/s" in _option_help(text, "--u-max-m-s")


def test_sim_help_shows_the_simulations_defaults():
    text = _help("sim")
    assert "default 0" in _option_help(text, "--cue-threshold")
    assert "default decay" in _option_help(text, "--epsilon-schedule")
    assert "diagonal" in _option_help(text, "--action-lengths-m")
    assert "18° steps" in _option_help(text, "--action-angles-rad")


def _all_parsers(parser, path=("kobot",)):
    yield path, parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield from _all_parsers(sub, path + (name,))


@pytest.mark.parametrize("path, parser", list(_all_parsers(build_parser())),
                         ids=lambda v: " ".join(v) if isinstance(v, tuple) else "")
def test_no_help_shows_placeholders_or_raw_floats(path, parser):
    text = parser.format_help()
    assert "BP_" not in text
    assert not re.search(r"\d\.\d{6,}", text), re.search(r"\d\.\d{6,}", text).group(0)
    assert "%(default)" not in text


def _options_without_help():
    missing = []
    for path, parser in _all_parsers(build_parser()):
        for action in parser._actions:
            if isinstance(action, (argparse._HelpAction, argparse._SubParsersAction)):
                continue
            if action.help == argparse.SUPPRESS:
                continue
            if not (action.help or "").strip():
                name = "/".join(action.option_strings) or action.dest
                missing.append(f"{' '.join(path)} {name}")
    return missing


def test_every_option_and_argument_of_every_command_says_what_it_does():
    missing = _options_without_help()
    assert not missing, "options without help text: " + ", ".join(missing)


def test_the_help_check_sees_an_option_without_help():
    parser = argparse.ArgumentParser(prog="probe")
    parser.add_argument("--quiet-one")
    found = [a for a in parser._actions if not isinstance(a, argparse._HelpAction)
             and not (a.help or "").strip()]
    assert [a.dest for a in found] == ["quiet_one"]


def test_kobot_version_is_the_packages_version():
    from importlib.metadata import version

    import kobot

    proc = subprocess.run([sys.executable, "-m", "kobot.cli", "--version"], capture_output=True,
                          text=True, timeout=120, check=True)
    assert proc.stdout.strip() == f"kobot {version('kobot')}" == f"kobot {kobot.__version__}"
    from pathlib import Path

    assert (Path(kobot.__file__).parent / "py.typed").is_file()


def test_each_command_is_found_in_the_module_that_registers_it():
    """`kobot CMD` imports only CMD's module (kobot.cli.main.COMMAND_MODULES): that table names,
    for every command of the full parser, the module that really registers it."""
    import importlib

    from kobot.cli.main import COMMAND_MODULES, SUBCOMMAND_MODULES

    registered = {}
    for name in SUBCOMMAND_MODULES:
        sub = argparse.ArgumentParser().add_subparsers()
        importlib.import_module(name).register(sub)
        registered.update(dict.fromkeys(sub.choices, name))
    assert registered == COMMAND_MODULES
    full = build_parser()._subparsers._group_actions[0].choices
    assert set(full) == set(COMMAND_MODULES)
    for command, module in COMMAND_MODULES.items():
        only = build_parser(command)._subparsers._group_actions[0].choices
        assert set(only) == {c for c, m in COMMAND_MODULES.items() if m == module}


def test_a_command_starts_without_importing_the_other_commands(monkeypatch):
    code = ("import sys; from kobot.cli.main import build_parser; build_parser('run'); "
            "print(' '.join(sorted(sys.modules)))")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120, check=True)
    imported = set(proc.stdout.split())
    assert "kobot.cli.run" in imported
    for other in ("kobot.cli.swarm", "kobot.cli.supervisor", "kobot.cli.bench", "kobot.cli.sim",
                  "kobot.controller.supervision", "kobot.controller.supervision_wire",
                  "kobot.protocol.stm32_bootloader"):
        assert other not in imported
    # and `kobot run ...` asks for just that command's parser
    from kobot.cli import main as cli_main

    asked = []
    real = cli_main.build_parser
    monkeypatch.setattr(cli_main, "build_parser", lambda command=None: asked.append(command)
                        or real(command))
    with pytest.raises(SystemExit):
        cli_main.main(["run", "--help"])
    with pytest.raises(SystemExit):
        cli_main.main(["--version"])
    assert asked == ["run", None]
