"""Package discovery for the one `kobot` distribution.

Each top-level folder that holds an ``__init__.py`` is a layer and installs as ``kobot.<folder>``
(protocol/, controller/, world/, emulator/, sim/, cli/), except top/, which is the ``kobot``
package itself (``kobot.__version__`` and the ``py.typed`` marker). Every folder below a layer
goes into the wheel
with every file in it: Python modules, and the data read at run time (register-map specs,
conformance vectors, generated references, READMEs). A folder of data without an
``__init__.py`` (protocol/vectors/llc/, protocol/docs/) installs as a namespace package, which
is how setuptools wants data folders named. Nothing here lists a package or a file by hand, so
nothing can be left out of the wheel; tests/test_wheel_install.py compares the wheel with
`git ls-files`.

The emulated boards (the firmware cores compiled for this machine, the extension
``kobot.emulator._kobot_boards``) are built by default when a C compiler is there, which makes a
platform wheel (``kobot-<v>-cp311-cp311-linux_x86_64.whl``). The environment variable
``KOBOT_BUILD_BOARDS`` chooses:

- unset or ``auto``: build them if the compiler works, else warn and install without them;
- ``0``: leave them out: a pure ``kobot-<v>-py3-none-any.whl``, the robot's wheel (a Pi Zero
  has no compiler and no emulator to run; ``make pi-bundle`` builds it so);
- ``1``: build them or fail (CI, to notice a compiler that does not work).
"""

import os
import sys
from pathlib import Path

from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext

ROOT = Path(__file__).parent
# top/ is the `kobot` package itself (kobot.__version__, py.typed); every other folder with an
# __init__.py is a layer, kobot.<folder>
TOP = "top"
LAYERS = sorted(p.parent.name for p in ROOT.glob("*/__init__.py") if p.parent.name != TOP)
# Never shipped: byte-code and caches (numba's on-disk cache lives in __pycache__ too).
SKIP_DIRS = {"__pycache__"}
SKIP_SUFFIXES = {".pyc", ".pyo", ".nbi", ".nbc", ".so"}  # .so: the boards built in a checkout


def _wanted(path: Path) -> bool:
    return not any(part in SKIP_DIRS or part.startswith(".") for part in path.parts)


package_dir = {"kobot": TOP}
packages = ["kobot"]
package_data = {"kobot": sorted(f.name for f in (ROOT / TOP).iterdir()
                                if f.is_file() and not f.name.endswith(".py"))}
for layer in LAYERS:
    folders = [Path(layer)] + sorted(d for d in Path(layer).rglob("*") if d.is_dir())
    for folder in folders:
        if not _wanted(folder.relative_to(layer)):
            continue
        files = sorted(f.name for f in (ROOT / folder).iterdir()
                       if f.is_file() and _wanted(Path(f.name)) and f.suffix not in SKIP_SUFFIXES)
        if not files:
            continue
        name = ".".join(("kobot",) + folder.parts)
        packages.append(name)
        package_dir[name] = folder.as_posix()
        data = [f for f in files if not f.endswith(".py")]
        if data:
            package_data[name] = data

# The emulated boards (kobot.emulator.native): the LLC and RnB firmware cores compiled for this
# machine from firmware/, one shared library loaded with ctypes. Optional: without a C compiler
# (a robot's `pip install kobot[pi]`) the install goes on without it, says so, and the emulator
# explains how to get it. The source list is shared with kobot.emulator.native (a checkout
# builds it at first use instead).
def _board_sources():
    sources, includes = [], []
    listing = ROOT / "emulator" / "native" / "sources.txt"
    if not listing.is_file():
        return None
    for line in listing.read_text().splitlines():
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        if line.startswith("-I"):
            includes.append(line[2:].strip())
        else:
            sources.append(line)
    if not all((ROOT / s).is_file() for s in sources):
        return None
    return sources, includes


BUILD_BOARDS = os.environ.get("KOBOT_BUILD_BOARDS", "auto").strip().lower() or "auto"
# as kobot.emulator.native.FAST_CFLAGS (setup.py cannot import the package it installs)
FAST_CFLAGS = ["-flto", "-fno-semantic-interposition"]
if BUILD_BOARDS not in ("auto", "0", "1"):
    sys.exit(f"KOBOT_BUILD_BOARDS={os.environ['KOBOT_BUILD_BOARDS']!r}: use 0 (leave the emulated "
             f"boards out: a pure wheel), 1 (build them or fail) or auto (the default)")


class OptionalBuildExt(build_ext):
    """build_ext that warns instead of failing: the compiled boards are for the emulator only
    (KOBOT_BUILD_BOARDS=1 makes a failure fatal)."""

    def run(self):
        try:
            super().run()
        except Exception as exc:  # noqa: BLE001 - no compiler at all (DistutilsPlatformError and kin)
            self._skip(exc)

    def build_extension(self, ext):
        # first with kobot.emulator.native's FAST_CFLAGS (link-time inlining across the cores'
        # files, direct calls), then without them for a toolchain that lacks LTO
        plain = list(ext.extra_compile_args), list(ext.extra_link_args)
        try:
            ext.extra_compile_args = plain[0] + FAST_CFLAGS
            ext.extra_link_args = plain[1] + FAST_CFLAGS
            super().build_extension(ext)
            return
        except Exception:  # noqa: BLE001 - retried with the plain flags below
            ext.extra_compile_args, ext.extra_link_args = plain
        try:
            super().build_extension(ext)
        except Exception as exc:  # noqa: BLE001 - the compiler failed, whatever it raised
            self._skip(exc)

    @staticmethod
    def _skip(exc):
        if BUILD_BOARDS == "1":
            raise exc
        print(f"WARNING: kobot's emulated boards (the firmware cores compiled for this machine) "
              f"were not built ({exc}). Everything else installs; the emulator needs them: install "
              f"a C compiler and reinstall kobot.", file=sys.stderr)


ext_modules = []
_found = _board_sources() if BUILD_BOARDS != "0" else None
if BUILD_BOARDS == "1" and _found is None:
    sys.exit("KOBOT_BUILD_BOARDS=1 but the firmware sources of the emulated boards are not here "
             "(emulator/native/sources.txt names them): build from a checkout or the sdist")
if _found is not None:
    ext_modules.append(Extension(
        "kobot.emulator._kobot_boards", sources=_found[0], include_dirs=_found[1],
        # as kobot.emulator.native.CFLAGS: the block check a byte at a time (firmware/common/kobot_crc.c)
        extra_compile_args=["-std=c11", "-O2", "-DKOBOT_CRC16_BYTE_TABLE"], libraries=["m"],
        optional=BUILD_BOARDS != "1"))

setup(packages=packages, package_dir=package_dir, package_data=package_data,
      ext_modules=ext_modules, cmdclass={"build_ext": OptionalBuildExt})
