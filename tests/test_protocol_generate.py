"""Generated files are fresh, compile for the host and for the Cortex-M3, and a hand edit is caught."""

import shutil
import subprocess

import pytest

from kobot.protocol import generate
from kobot.protocol.generate import C_DIR

COMMON = C_DIR.parent
FLAGS = ["-std=c11", "-Wall", "-Wextra", "-Werror", "-pedantic", f"-I{COMMON}", f"-I{C_DIR}", "-c"]


def test_committed_generated_files_are_fresh():
    assert generate.stale() == []


@pytest.mark.parametrize("board", ["llc", "rnb"])
@pytest.mark.parametrize("compiler", [["gcc"], ["arm-none-eabi-gcc", "-mcpu=cortex-m3", "-mthumb"]],
                         ids=["host-gcc", "arm-none-eabi-gcc"])
def test_generated_c_compiles_warning_free(board, compiler, tmp_path):
    if shutil.which(compiler[0]) is None:
        pytest.fail(f"{compiler[0]} is missing: run `make test`, which installs it")
    src = tmp_path / "use.c"
    # Use the header the way firmware does: structs over the reset image, the map descriptor.
    src.write_text(f'#include "{board}_map.h"\n'
                   f"int use(void) {{ const {board}_telemetry_t *t = (const void *)"
                   f"&{board.upper()}_RESET_IMAGE[{board.upper()}_BLOCK_TELEMETRY_OFFSET];\n"
                   f"  return (int)t->seq + {board.upper()}_MAP.n_regs; }}\n")
    for unit in (src, C_DIR / f"{board}_map.c"):
        subprocess.run([*compiler, *FLAGS, str(unit), "-o", str(tmp_path / (unit.stem + ".o"))],
                       check=True)


def test_staleness_check_catches_a_hand_edit(tmp_path, monkeypatch):
    for name in ("C_DIR", "PY_DIR", "DOC_DIR"):
        d = tmp_path / name
        shutil.copytree(getattr(generate, name), d)
        monkeypatch.setattr(generate, name, d)
    assert generate.stale() == []
    edited = tmp_path / "C_DIR" / "llc_map.h"
    edited.write_text(edited.read_text().replace("#define LLC_I2C_ADDRESS 0x14u",
                                                 "#define LLC_I2C_ADDRESS 0x15u"))
    problems = generate.stale()
    assert [p for p, _ in problems] == [edited]
    (tmp_path / "PY_DIR" / "rnb_map.py").unlink()
    assert any(p.name == "rnb_map.py" and why == "missing" for p, why in generate.stale())


def test_kobot_protocol_check_names_the_stale_file(tmp_path, monkeypatch, capsys):
    from kobot.cli.main import main

    for name in ("C_DIR", "PY_DIR", "DOC_DIR"):
        d = tmp_path / name
        shutil.copytree(getattr(generate, name), d)
        monkeypatch.setattr(generate, name, d)
    doc = tmp_path / "DOC_DIR" / "rnb.md"
    doc.write_text(doc.read_text() + "\nhand edit\n")
    assert main(["protocol", "check"]) == 1
    assert "rnb.md" in capsys.readouterr().err
    assert main(["protocol", "generate"]) == 0
    assert main(["protocol", "check"]) == 0


def test_every_generated_file_says_it_is_generated():
    for path in generate.all_outputs():
        assert "DO NOT EDIT" in path.read_text()[:400], path


def test_docs_state_the_bus_time_of_a_control_cycle():
    text = (generate.DOC_DIR / "llc.md").read_text()
    assert "per cycle" in text and "bus load" in text


def test_a_badly_named_constant_is_one_line_exit_2_and_nothing_is_written(tmp_path, monkeypatch, capsys):
    import kobot.protocol.constants as constants_mod
    from kobot.cli.main import main as kobot_main
    from kobot.protocol import generate as generate_mod

    bad = tmp_path / "robot.toml"
    bad.write_text(constants_mod.ROBOT_SPEC.read_text().replace("[constants.axle_m]", "[constants.axle]"))
    real_load = constants_mod.load
    monkeypatch.setattr(constants_mod, "load", lambda path=bad: real_load(path))
    written = []
    monkeypatch.setattr(generate_mod.Path, "write_text",
                        lambda self, *a, **k: written.append(self), raising=True)
    assert kobot_main(["protocol", "generate"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "'axle'" in err[0] and "must end with its unit" in err[0]
    assert "Traceback" not in err[0] and written == []
    assert kobot_main(["protocol", "check"]) == 1
    assert "'axle'" in capsys.readouterr().err
