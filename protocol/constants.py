"""The robot's physical constants, declared once in protocol/robot.toml (see that file).

Import the generated values (``kobot.protocol.generated.robot``) rather than this loader; the
loader is for the generator and its checks."""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import tomllib

ROBOT_SPEC = Path(__file__).resolve().parent / "robot.toml"
# a constant's name ends with its unit (docs: units in names)
UNIT_ENDINGS = ("_m", "_mm", "_m_s", "_ms", "_per_rev", "_sectors", "_id", "_i2c_address")


class ConstantsError(ValueError):
    """robot.toml is invalid; the message names the constant and the problem."""


@dataclass(frozen=True)
class Constant:
    name: str
    value: int | float
    doc: str
    source: str

    @property
    def is_int(self) -> bool:
        return isinstance(self.value, int)


def load(path: Path = ROBOT_SPEC) -> tuple[dict, list[Constant]]:
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise ConstantsError(f"{path.name}: not valid TOML: {exc}") from None
    robot = data.get("robot", {})
    out = []
    for name, c in data.get("constants", {}).items():
        where = f"{path.name}: constant {name!r}"
        if not re.fullmatch(r"[a-z][a-z0-9_]*", name):
            raise ConstantsError(f"{where}: names are lower_snake_case")
        if not (name.endswith(UNIT_ENDINGS) or name in ("rnb_sectors",)):
            raise ConstantsError(f"{where}: the name must end with its unit ({', '.join(UNIT_ENDINGS)})")
        value = c.get("value")
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConstantsError(f"{where}: value must be a number")
        if not c.get("doc") or not c.get("source"):
            raise ConstantsError(f"{where}: needs a doc and a source")
        out.append(Constant(name, value, c["doc"], c["source"]))
    return robot, out
