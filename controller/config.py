"""The robot's config file (TOML): who the robot is, how it talks to the swarm, where its files are.

A robot reads one file, by default ``/etc/kobot/robot.toml``. Every key is checked when the file is
loaded, so a typo or a missing swarm key stops the robot at start-up with a message naming the key
and saying what to put there, instead of failing half-way through an experiment. Unknown keys are
refused for the same reason (a misspelt ``save_every_updates`` would otherwise be silently ignored).

Example (all keys; only ``robot_id`` and ``swarm.key_hex`` are required)::

    robot_id = 3

    [swarm]
    key_hex = "3f1c...64 hex digits..."     # shared by every robot of the swarm
    udp_port = 47800
    broadcast_address = "192.168.4.255"
    supervision_port = 47801               # `kobot swarm` (default udp_port + 1)
    sharing = "wifi"                       # SRLA's tables: "wifi" (UDP) or "ir" (the RnB board)

    [files]                                  # relative paths are relative to this file
    odometry_calibration = "odometry.toml"
    camera_calibration = "camera.toml"
    floor_calibration = "floor.toml"
    state = "/var/lib/kobot/learning-state.json"

    [persistence]
    save_every_updates = 10

Python 3.11's ``tomllib`` reads the file; on 3.10 the ``tomli`` backport (a base dependency).
"""

from __future__ import annotations

import ipaddress
import secrets
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from kobot.protocol.generated.robot import MAX_ROBOT_ID as _MAX_ROBOT_ID

try:
    import tomllib
except ModuleNotFoundError:  # pragma: no cover - Python 3.10
    import tomli as tomllib

DEFAULT_CONFIG_PATH = Path("/etc/kobot/robot.toml")
DEFAULT_UDP_PORT = 47800
#: how SRLA's tables may travel (swarm.sharing, `kobot run --sharing`)
SHARINGS = ("wifi", "ir")
DEFAULT_BROADCAST_ADDRESS = "255.255.255.255"
DEFAULT_SAVE_EVERY_UPDATES = 10
# 128 bits is the least HMAC-SHA256 keys should carry; 32 bytes (64 hex digits) is recommended.
MIN_SWARM_KEY_BYTES = 16
# Robot IDs are what the RnB board sends, one byte with 255 meaning none: 0..254
# (protocol/robot.toml's max_robot_id; the Q-table datagrams carry them as uint16).
MAX_ROBOT_ID = _MAX_ROBOT_ID

_KEY_HELP = (
    f"put a shared secret of at least {MIN_SWARM_KEY_BYTES} bytes as hex there, the same on every "
    'robot, e.g. the output of: python3 -c "import secrets; print(secrets.token_hex(32))"'
)

_ALLOWED = {
    "": {"robot_id", "swarm", "files", "persistence"},
    "swarm": {"key_hex", "udp_port", "broadcast_address", "supervision_port", "sharing"},
    "files": {"odometry_calibration", "camera_calibration", "floor_calibration", "state"},
    "persistence": {"save_every_updates"},
}


def check_swarm_key(key: bytes) -> bytes:
    """The swarm key as bytes, or ValueError: HMAC-SHA256 keys of fewer than 16 bytes are weak."""
    if not isinstance(key, (bytes, bytearray)) or len(key) < MIN_SWARM_KEY_BYTES:
        raise ValueError(f"the swarm key must be at least {MIN_SWARM_KEY_BYTES} bytes; set "
                         "swarm.key_hex in the config")
    return bytes(key)


class ConfigError(ValueError):
    """A config file that cannot be used; the message names the key and what to put there."""


@dataclass(frozen=True)
class RobotConfig:
    robot_id: int
    swarm_key: bytes
    udp_port: int = DEFAULT_UDP_PORT
    broadcast_address: str = DEFAULT_BROADCAST_ADDRESS
    supervision_port: int = DEFAULT_UDP_PORT + 1
    odometry_calibration_path: Path | None = None
    camera_calibration_path: Path | None = None
    floor_calibration_path: Path | None = None
    state_path: Path | None = None
    save_every_updates: int = DEFAULT_SAVE_EVERY_UPDATES
    #: how SRLA's Q-tables travel: "wifi" (UDP, kobot.controller.comms) or "ir" (the RnB board's
    #: infrared link, kobot.controller.irshare)
    sharing: str = "wifi"

    def __repr__(self) -> str:
        # The key must never end up in a log line through a repr.
        return (
            f"RobotConfig(robot_id={self.robot_id}, swarm_key=<{len(self.swarm_key)} bytes>, "
            f"udp_port={self.udp_port}, broadcast_address={self.broadcast_address!r}, "
            f"supervision_port={self.supervision_port}, "
            f"odometry_calibration_path={self.odometry_calibration_path}, "
            f"camera_calibration_path={self.camera_calibration_path}, "
            f"floor_calibration_path={self.floor_calibration_path}, "
            f"state_path={self.state_path}, save_every_updates={self.save_every_updates}, "
            f"sharing={self.sharing!r})"
        )


def generate_swarm_key_hex(n_bytes: int = 32) -> str:
    """A fresh random swarm key as hex, for writing a new config."""
    return secrets.token_hex(n_bytes)


MAX_CONFIG_BYTES = 1 << 20   # a config is a few hundred bytes; anything near this is not one


def load_config(path: str | Path = DEFAULT_CONFIG_PATH) -> RobotConfig:
    """Read and validate the robot's TOML config file."""
    from kobot.controller.safefile import NotRegularFileError, read_regular_file

    path = Path(path)
    try:
        raw = read_regular_file(path, MAX_CONFIG_BYTES)
    except FileNotFoundError:
        raise ConfigError(
            f"{path}: no such config file; create it (see docs/robot.md, 'The config file') "
            f"or pass --config FILE"
        ) from None
    except NotRegularFileError as exc:
        raise ConfigError(f"{path}: is {exc.strerror}, not a regular file; pass the config "
                          "file itself") from None
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read the config file: {exc.strerror}") from None
    try:
        data = tomllib.loads(raw.decode("utf-8"))
    except UnicodeDecodeError:
        raise ConfigError(f"{path}: not UTF-8 text; save the config file as UTF-8") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML ({exc}); fix the syntax at that line") from None
    return parse_config(data, source=str(path), base_dir=path.parent)


def _udp_port(swarm) -> int:
    port = swarm.get("udp_port", DEFAULT_UDP_PORT) if isinstance(swarm, dict) else DEFAULT_UDP_PORT
    return port if isinstance(port, int) and not isinstance(port, bool) and 1024 <= port < 65535 \
        else DEFAULT_UDP_PORT


def parse_config(
    data: dict[str, Any], source: str = "<config>", base_dir: Path | None = None
) -> RobotConfig:
    """Validate an already parsed config table; relative file paths resolve against ``base_dir``."""
    v = _Validator(source, base_dir or Path.cwd())
    v.check_unknown(data, "")
    robot_id = v.integer(data, "robot_id", required=True, low=0, high=MAX_ROBOT_ID,
                         hint="the robot's number, the same as its RnB board's robot ID")
    swarm = v.table(data, "swarm", required=True)
    files = v.table(data, "files")
    persistence = v.table(data, "persistence")
    return RobotConfig(
        robot_id=robot_id,
        swarm_key=v.swarm_key(swarm),
        udp_port=v.integer(swarm, "swarm.udp_port", default=DEFAULT_UDP_PORT, low=1024,
                           high=65535, hint="a free UDP port above 1023, the same on every robot"),
        broadcast_address=v.ipv4(swarm, "swarm.broadcast_address",
                                 default=DEFAULT_BROADCAST_ADDRESS),
        supervision_port=v.integer(swarm, "swarm.supervision_port",
                                   default=_udp_port(swarm) + 1, low=1024, high=65535,
                                   hint="the port `kobot swarm` listens on, the same on every "
                                        "robot and not swarm.udp_port"),
        odometry_calibration_path=v.path(files, "files.odometry_calibration"),
        camera_calibration_path=v.path(files, "files.camera_calibration"),
        floor_calibration_path=v.path(files, "files.floor_calibration"),
        state_path=v.path(files, "files.state"),
        save_every_updates=v.integer(persistence, "persistence.save_every_updates",
                                     default=DEFAULT_SAVE_EVERY_UPDATES, low=1, high=1_000_000,
                                     hint="how many Q-table updates may be lost at most"),
        sharing=v.choice(swarm, "swarm.sharing", SHARINGS, default="wifi",
                         hint="how SRLA's robots swap Q-tables: over Wi-Fi (UDP) or over the "
                              "RnB board's infrared link"),
    )


class _Validator:
    def __init__(self, source: str, base_dir: Path):
        self.source = source
        self.base_dir = base_dir

    def fail(self, key: str, problem: str, what_to_put: str) -> ConfigError:
        return ConfigError(f"{self.source}: key '{key}' {problem}; {what_to_put}")

    def check_unknown(self, table: dict, section: str) -> None:
        for key in table:
            if key not in _ALLOWED[section]:
                full = f"{section}.{key}" if section else key
                known = ", ".join(sorted(_ALLOWED[section]))
                where = f"in [{section}]" if section else "at the top level"
                raise self.fail(full, "is not a known setting",
                                f"remove it or use one of the keys allowed {where}: {known}")

    def choice(self, table: dict, key: str, choices: tuple, *, default: str, hint: str) -> str:
        value = table.get(self._leaf(key), default)
        if value not in choices:
            raise self.fail(key, f"is {value!r}", f"use one of {', '.join(map(repr, choices))} ({hint})")
        return value

    def table(self, data: dict, name: str, required: bool = False) -> dict:
        if name not in data:
            if required:
                raise self.fail(name, "is missing",
                                f"add a [{name}] section (see docs/robot.md, 'The config file')")
            return {}
        value = data[name]
        if not isinstance(value, dict):
            raise self.fail(name, "must be a section", f"write it as a [{name}] table")
        self.check_unknown(value, name)
        return value

    @staticmethod
    def _leaf(key: str) -> str:
        return key.rsplit(".", 1)[-1]

    def integer(self, table: dict, key: str, *, required: bool = False, default: int = 0,
                low: int, high: int, hint: str) -> int:
        leaf = self._leaf(key)
        if leaf not in table:
            if required:
                raise self.fail(key, "is missing", f"add {leaf} = <integer {low}..{high}>: {hint}")
            return default
        value = table[leaf]
        # bool is an int subclass in Python; `robot_id = true` is a mistake, not 1.
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.fail(key, f"must be an integer, got {value!r}",
                            f"put an integer {low}..{high} there: {hint}")
        if not low <= value <= high:
            raise self.fail(key, f"is {value}, outside {low}..{high}",
                            f"put an integer {low}..{high} there: {hint}")
        return value

    def swarm_key(self, swarm: dict) -> bytes:
        key = "swarm.key_hex"
        if "key_hex" not in swarm:
            raise self.fail(key, "is missing (robots refuse to share Q-tables without a key)",
                            _KEY_HELP)
        value = swarm["key_hex"]
        if not isinstance(value, str):
            raise self.fail(key, "must be a string of hex digits", _KEY_HELP)
        text = value.strip().lower().removeprefix("0x")
        try:
            key_bytes = bytes.fromhex(text)
        except ValueError:
            raise self.fail(key, "is not hexadecimal (only 0-9 and a-f allowed)",
                            _KEY_HELP) from None
        if len(key_bytes) < MIN_SWARM_KEY_BYTES:
            raise self.fail(key, f"is too short ({len(key_bytes)} bytes)", _KEY_HELP)
        if len(set(key_bytes)) == 1:
            raise self.fail(key, "is one repeated byte, not a secret", _KEY_HELP)
        return key_bytes

    def ipv4(self, table: dict, key: str, default: str) -> str:
        leaf = self._leaf(key)
        if leaf not in table:
            return default
        value = table[leaf]
        hint = ("put the IPv4 broadcast address of the robots' network there, e.g. "
                "\"192.168.4.255\" (or \"255.255.255.255\")")
        if not isinstance(value, str):
            raise self.fail(key, "must be a string", hint)
        try:
            return str(ipaddress.IPv4Address(value.strip()))
        except ipaddress.AddressValueError:
            raise self.fail(key, f"is {value!r}, not an IPv4 address", hint) from None

    def path(self, table: dict, key: str) -> Path | None:
        leaf = self._leaf(key)
        if leaf not in table:
            return None
        value = table[leaf]
        if not isinstance(value, str) or not value.strip():
            raise self.fail(key, "must be a non-empty string",
                            "put a file path there (relative to the config file's folder)")
        p = Path(value.strip()).expanduser()
        return p if p.is_absolute() else self.base_dir / p
