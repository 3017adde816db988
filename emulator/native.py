"""The emulated boards' C library: the LLC and RnB firmware cores built for this machine.

The library holds every robot's two boards (``emulator/native/kobot_boards.c`` over the cores,
the register file, the generated maps and each board's host port in ``firmware/``) and steps them
all with one call per 20 ms tick. Where it comes from, in this order:

1. a checkout (the firmware sources next to this package): compiled at first use with the
   system's C compiler into a cache directory (``$KOBOT_CACHE_DIR``, else
   ``~/.cache/kobot/boards``), under a hash of every source and header, so an edit of the
   firmware is picked up by the next run and a concurrent first use builds only once;
2. the extension ``kobot.emulator._kobot_boards`` that ``pip install`` builds (setup.py's
   optional build_ext) when a C compiler is there.

Without either, :func:`load` raises :class:`BoardsUnavailable` with what to do, which differs:
a checkout needs a C compiler; an installed copy has no firmware sources, so it needs the
platform wheel or a reinstall from the sdist or a checkout with a compiler. The robot's wheel
(``make pi-bundle``: ``KOBOT_BUILD_BOARDS=0``, pure Python) leaves the library out; a robot
never needs this module.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import shlex
import shutil
import subprocess
import sys
import sysconfig
import tempfile
from pathlib import Path

import numpy as np

ABI_VERSION = 5  # 2: the motor model's own entry points (kb_motor_*); 3: kb_transfer; 4: kb_rnb_ir_*;
#                 5: kb_rnb_skip_idle, kb_rnb_passes, kb_rnb_clock
LLC, RNB = 0, 1
PACKAGE_DIR = Path(__file__).resolve().parent
ROOT = PACKAGE_DIR.parent
SOURCES_FILE = PACKAGE_DIR / "native" / "sources.txt"
#: -DKOBOT_CRC16_BYTE_TABLE: the block check a byte at a time through a 512-byte table
#: (firmware/common/kobot_crc.c; the boards' flash keeps the 32-byte nibble table): the same CRC,
#: and every board seals each published block every tick
CFLAGS = ["-std=c11", "-O2", "-DKOBOT_CRC16_BYTE_TABLE", "-fPIC", "-shared"]
#: Tried first: the cores' many small functions across files (the RnB's decoders, the ToF
#: driver's bus calls) inlined and called directly rather than through the PLT, which a shared
#: library's default (every global function interposable) forbids. No floating-point or other
#: semantics change (ISO C, no fast-math): the same results, a tick about a quarter faster.
#: A toolchain without link-time optimisation builds with CFLAGS alone.
FAST_CFLAGS = ["-flto", "-fno-semantic-interposition"]


class BoardsUnavailable(RuntimeError):
    """The compiled boards are not there and cannot be built here."""


def read_sources(root: Path = ROOT, sources_file: Path = SOURCES_FILE) -> tuple[list[Path], list[Path]]:
    """(C sources, include directories) of the library, from ``native/sources.txt``."""
    sources, includes = [], []
    for line in sources_file.read_text().splitlines():
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        if line.startswith("-I"):
            includes.append(root / line[2:].strip())
        else:
            sources.append(root / line)
    return sources, includes


def _checkout_sources() -> tuple[list[Path], list[Path]] | None:
    if not SOURCES_FILE.is_file():
        return None
    sources, includes = read_sources()
    if all(p.is_file() for p in sources) and all(d.is_dir() for d in includes):
        return sources, includes
    return None


def _digest(sources: list[Path], includes: list[Path], cc: list[str]) -> str:
    h = hashlib.sha256()
    h.update(" ".join(cc + CFLAGS + FAST_CFLAGS).encode())
    files = list(sources) + sorted({f for d in includes for f in d.glob("*.h")})
    for f in files:
        h.update(str(f.relative_to(ROOT)).encode())
        h.update(f.read_bytes())
    return h.hexdigest()[:16]


def _compiler() -> list[str] | None:
    cc = os.environ.get("CC") or sysconfig.get_config_var("CC") or "cc"
    cmd = shlex.split(cc)
    if cmd and shutil.which(cmd[0]):
        return cmd
    for name in ("cc", "gcc", "clang"):
        if shutil.which(name):
            return [name]
    return None


def cache_dir() -> Path:
    base = os.environ.get("KOBOT_CACHE_DIR")
    return Path(base) if base else Path.home() / ".cache" / "kobot" / "boards"


def build_from_checkout(sources: list[Path], includes: list[Path]) -> Path:
    cc = _compiler()
    if cc is None:
        raise BoardsUnavailable(_NO_COMPILER_IN_CHECKOUT)
    digest = _digest(sources, includes, cc)
    out_dir = cache_dir() / digest
    lib = out_dir / "libkobot_boards.so"
    if lib.is_file():
        return lib
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError:  # a read-only home: build into the temporary directory instead
        out_dir = Path(tempfile.gettempdir()) / "kobot-boards" / digest
        lib = out_dir / "libkobot_boards.so"
        if lib.is_file():
            return lib
        out_dir.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(suffix=".so", dir=out_dir)
    os.close(fd)
    for flags in (CFLAGS + FAST_CFLAGS, CFLAGS):
        cmd = [*cc, *flags, *(f"-I{d}" for d in includes), *map(str, sources), "-lm", "-o", tmp]
        proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
        if proc.returncode == 0:
            break
    if proc.returncode != 0:
        os.unlink(tmp)
        raise BoardsUnavailable(f"building the emulated boards failed ({' '.join(cc)}):\n"
                                f"{proc.stderr.strip()}")
    os.replace(tmp, lib)  # atomic: a concurrent first use sees the whole library or none
    return lib


def _packaged() -> Path | None:
    suffixes = (sysconfig.get_config_var("EXT_SUFFIX") or ".so", ".so")
    for suffix in suffixes:
        p = PACKAGE_DIR / f"_kobot_boards{suffix}"
        if p.is_file():
            return p
    return None


_WHAT = "the emulated boards (the LLC and RnB firmware cores compiled for this machine)"
_NO_COMPILER_IN_CHECKOUT = (
    f"{_WHAT} are built from this checkout's firmware sources at first use, and there is no C "
    f"compiler: install a C compiler (Debian/Ubuntu: `sudo apt-get install gcc`) or name one in "
    f"$CC")


def _not_installed() -> str:
    """What to do in an installed copy without the compiled boards (a robot's pure wheel, or an
    install from the sdist that found no compiler): it holds no firmware sources to build from."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        sdist = f"kobot-{version('kobot')}.tar.gz"
    except PackageNotFoundError:  # not installed as a distribution (a copied tree)
        sdist = "kobot-<version>.tar.gz"
    return (f"{_WHAT} are not in this installed copy of kobot ({PACKAGE_DIR}), which has no "
            f"firmware sources to build them from (the robot's wheel, `make pi-bundle` or "
            f"KOBOT_BUILD_BOARDS=0, leaves them out): install the default wheel built for this "
            f"machine (`python -m build` in a checkout, kobot-<version>-cp*-<platform>.whl), or "
            f"install a C compiler (Debian/Ubuntu: `sudo apt-get install gcc`) and reinstall from "
            f"the sdist or a checkout (`pip install --force-reinstall --no-deps {sdist}` or "
            f"`pip install -e CHECKOUT`)")


_LIB: ctypes.CDLL | None = None


def library_path() -> Path:
    found = _checkout_sources()
    if found is not None:
        return build_from_checkout(*found)
    packaged = _packaged()
    if packaged is not None:
        return packaged
    raise BoardsUnavailable(_not_installed())


def load() -> ctypes.CDLL:
    """The library, bound (built first if needed)."""
    global _LIB
    if _LIB is None:
        lib = ctypes.CDLL(str(library_path()))
        lib.kb_abi_version.restype = ctypes.c_uint32
        lib.kb_abi_version.argtypes = []
        if lib.kb_abi_version() != ABI_VERSION:  # before binding: an older one lacks entry points
            raise BoardsUnavailable(f"the compiled boards speak ABI {lib.kb_abi_version()}, this "
                                    f"emulator {ABI_VERSION}: reinstall kobot")
        _bind(lib)
        _LIB = lib
    return _LIB


def _bind(lib: ctypes.CDLL) -> None:
    P, U32, U8, I32 = ctypes.c_void_p, ctypes.c_uint32, ctypes.c_uint8, ctypes.c_int
    buf = ctypes.c_char_p
    sigs = {
        "kb_abi_version": (U32, []),
        "kb_map_size": (U32, [U32]),
        "kb_new": (P, [U32, ctypes.POINTER(U32), ctypes.c_float]),
        "kb_free": (None, [P]),
        "kb_start_write": (None, [P, U32, U32]),
        "kb_rx": (None, [P, U32, U32, U8]),
        "kb_rx_many": (None, [P, U32, U32, buf, U32]),
        "kb_start_read": (None, [P, U32, U32]),
        "kb_tx": (U8, [P, U32, U32]),
        "kb_tx_many": (None, [P, U32, U32, ctypes.c_void_p, U32]),
        "kb_stop": (None, [P, U32, U32]),
        "kb_transfer": (None, [P, U32, U32, ctypes.c_void_p, U32, ctypes.c_void_p, U32]),
        "kb_device_write": (I32, [P, U32, U32, ctypes.c_uint16, buf, U32]),
        "kb_published": (None, [P, U32, U32, ctypes.c_void_p]),
        "kb_rf_reinit": (None, [P, U32, U32]),
        "kb_rf_tick": (None, [P, U32, U32, U32]),
        "kb_reset": (None, [P, U32, U32, U8]),
        "kb_step": (None, [P] * 7),
        "kb_llc_encoder_stuck": (None, [P, U32, U32, I32]),
        "kb_llc_stall": (None, [P, U32, U32, I32]),
        "kb_llc_noise_burst": (None, [P, U32, U32, ctypes.c_float]),
        "kb_llc_noise_burst_left": (U32, [P, U32]),
        "kb_llc_ultrasonic": (None, [P, U32, ctypes.c_uint16]),
        "kb_llc_track_speed": (ctypes.c_float, [P, U32, U32]),
        "kb_rnb_dead": (None, [P, U32, U32, I32]),
        "kb_rnb_emitting": (I32, [P, U32]),
        "kb_rnb_own_id": (I32, [P, U32]),
        "kb_rnb_bursts": (U32, [P, U32]),
        "kb_rnb_skip_idle": (None, [P, U32, I32]),
        "kb_rnb_passes": (None, [P, U32, ctypes.POINTER(U32), ctypes.POINTER(U32)]),
        "kb_rnb_clock": (None, [P, U32, ctypes.POINTER(U32)]),
        "kb_rnb_ir_symbol_error_ppm": (None, [P, U32, U32]),
        "kb_rnb_ir_symbol_errors": (U32, [P, U32]), "kb_rnb_ir_frames": (U32, [P, U32]),
        "kb_rnb_ir_aborts": (U32, [P, U32]),
        "kb_llc_floor_response_adc": (None, [ctypes.POINTER(ctypes.c_float)] * 2),
        "kb_motor_new": (P, []),
        "kb_motor_free": (None, [P]),
        "kb_motor_step": (ctypes.c_float, [P, ctypes.c_float, I32, ctypes.c_float]),
        "kb_motor_speed": (ctypes.c_float, [P]),
        "kb_motor_position": (ctypes.c_double, [P]),
        "kb_motor_stall": (None, [P, I32]),
    }
    for name, (res, args) in sigs.items():
        f = getattr(lib, name)
        f.restype = res
        f.argtypes = args


def unchecked(lib: ctypes.CDLL, name: str):
    """A second handle on entry point ``name`` returning nothing, without ``argtypes``: for the
    calls made every tick and every bus transaction, where ctypes' conversion of the declared
    arguments cost more than the call itself (kb_transfer: 1.7 us with them, 0.6 us without).
    The caller passes what C expects as it is: pointers as ``ctypes.c_void_p``, ctypes arrays or
    pointers (or None), counts and indices as small Python ints (C ints)."""
    fn = lib[name]  # a new function object: the checked binding (lib.<name>) stays as it is
    fn.restype = None
    return fn


class NativeBoards:
    """Both boards of ``n`` robots in the C library, stepped together by :meth:`step`."""

    def __init__(self, n: int, seeds: list[int] | None = None, adc_noise_counts: float = 8.0) -> None:
        self.lib = load()
        self.n = n
        seeds = list(seeds) if seeds is not None else list(range(1, n + 1))
        arr = (ctypes.c_uint32 * n)(*[s & 0xFFFFFFFF for s in seeds])
        self.handle = self.lib.kb_new(n, arr, float(adc_noise_counts))
        if not self.handle:
            raise MemoryError("could not allocate the emulated boards")
        self.moved_m = np.zeros(2 * n)
        self.ticks = 0

    def __del__(self) -> None:
        h, self.handle = getattr(self, "handle", None), None
        if h and self.lib is not None:
            self.lib.kb_free(h)

    def bind(self, travel_m: np.ndarray, floor: np.ndarray, rnb_range_m: np.ndarray,
             rnb_class: np.ndarray, rnb_other: np.ndarray) -> None:
        """The arrays :meth:`step` reads, kept so that a tick passes bare pointers: travel
        (n, 2) metres, floor (n, 4) intensity 0..255, and per RnB sector (n, 8) the range (m),
        the class (int32: 0 none, 1 obstacle, 2 robot) and the index of the robot seen (int32,
        -1 none). All C-contiguous."""
        n = self.n
        for name, a, shape, dtype in (("travel", travel_m, (n, 2), np.float64),
                                      ("floor", floor, (n, 4), np.float64),
                                      ("rnb_range", rnb_range_m, (n, 8), np.float64),
                                      ("rnb_class", rnb_class, (n, 8), np.int32),
                                      ("rnb_other", rnb_other, (n, 8), np.int32)):
            if a.shape != shape or a.dtype != dtype or not a.flags.c_contiguous:
                raise ValueError(f"{name}: need a C-contiguous {dtype.__name__} array of shape "
                                 f"{shape}, got {a.dtype} {a.shape}")
        self._bound = (travel_m, floor, rnb_range_m, rnb_class, rnb_other)  # keep them alive
        self._args = tuple(ctypes.c_void_p(p) for p in (
            self.handle, *(a.ctypes.data for a in self._bound), self.moved_m.ctypes.data))
        self._step = unchecked(self.lib, "kb_step")

    def step(self) -> np.ndarray:
        """One 20 ms tick of every board, from the bound arrays (:meth:`bind`). Returns the
        distance each track moved in the tick, (n, 2) metres, flattened."""
        self._step(*self._args)
        self.ticks += 1
        return self.moved_m

    def skip_idle_passes(self, on: bool) -> None:
        """Whether the RnB cores' main loops skip their idle passes (the default: a pass with
        nothing due changes nothing) or run every one (the reference the tests compare with)."""
        for i in range(self.n):
            self.lib.kb_rnb_skip_idle(self.handle, i, int(bool(on)))

    def rnb_passes(self, i: int) -> tuple[int, int]:
        """Robot ``i``'s RnB main-loop passes so far: (run, skipped as idle)."""
        run, skipped = ctypes.c_uint32(), ctypes.c_uint32()
        self.lib.kb_rnb_passes(self.handle, i, ctypes.byref(run), ctypes.byref(skipped))
        return run.value, skipped.value

    def rnb_clock(self, i: int) -> tuple[int, int, int, int]:
        """When robot ``i``'s RnB loop acted: its clock (us, bus time included), its sensor-bus
        transactions, the ring's refreshes and when the last one started (us)."""
        out = (ctypes.c_uint32 * 4)()
        self.lib.kb_rnb_clock(self.handle, i, out)
        return tuple(out)


class NativeMotor:
    """One track's motor in the library: the project's one motor/track model
    (``firmware/llc_bluepill/host/motor_model.c``, the same the cores' host port drives), for a
    board that computes its own duty (the flashed LLC image on the emulated STM32F103)."""

    def __init__(self) -> None:
        self.lib = load()
        self.handle = self.lib.kb_motor_new()
        if not self.handle:
            raise MemoryError("could not allocate a motor model")

    def __del__(self) -> None:
        h, self.handle = getattr(self, "handle", None), None
        if h and getattr(self, "lib", None) is not None:
            self.lib.kb_motor_free(h)

    def step(self, duty: float, brake: bool, dt_s: float) -> float:
        """Advance ``dt_s`` (integrated in 1 ms steps) at ``duty`` -1..1, the bridge braking
        (``brake``) or coasting in its off time. Returns the distance the track moved (m)."""
        return float(self.lib.kb_motor_step(self.handle, float(duty), int(bool(brake)),
                                            float(dt_s)))

    @property
    def speed_m_s(self) -> float:
        return float(self.lib.kb_motor_speed(self.handle))

    @property
    def position_m(self) -> float:
        return float(self.lib.kb_motor_position(self.handle))

    def set_stalled(self, on: bool) -> None:
        """Hold the track still (a wall, a hand) or let it go."""
        self.lib.kb_motor_stall(self.handle, int(bool(on)))


def describe() -> str:
    """Where the boards come from (for `kobot doctor` and the benchmark)."""
    try:
        return str(library_path())
    except BoardsUnavailable as exc:
        return f"unavailable: {exc}"


if __name__ == "__main__":  # pragma: no cover - `python -m kobot.emulator.native`: build now
    try:
        print(library_path())
    except BoardsUnavailable as exc:
        print(exc, file=sys.stderr)
        sys.exit(3)
