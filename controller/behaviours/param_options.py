"""Behaviour parameters on the command line: one --option per BehaviourParams field, its help
text from the field's comment in params.py, its unit from its name.
"""

from __future__ import annotations

import argparse
import math
from dataclasses import fields

from .params import (
    CHOICES,
    LAB_WAIT_CONST,
    LINEAR_WAIT_CONST,
    SIM_ANGLES_DEG,
    SIM_LENGTH_FRACTIONS,
    BehaviourParams,
)


def _float_list(text):
    try:
        values = tuple(float(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}") from None
    if not values:
        raise argparse.ArgumentTypeError("expected at least one number")
    return values


_UNITS = (("_m_s", "m/s"), ("_rad_s", "rad/s"), ("_per_s", "1/s"), ("_hz", "Hz"), ("_rad", "rad"),
          ("_m", "m"), ("_s", "s"))


def field_unit(name):
    """The unit a field's name ends in ("w_max_s" -> "s"), "" when it has none."""
    for suffix, unit in _UNITS:
        if name.endswith(suffix):
            return unit
    return ""


def format_value(value, unit=""):
    """A default as a person reads it: 4 significant digits, the unit, radians also in degrees."""
    if isinstance(value, tuple):
        if unit == "rad":
            return (", ".join(f"{v:.4g}" for v in value) + " rad ("
                    + ", ".join(f"{math.degrees(v):.4g}°" for v in value) + ")")
        return ", ".join(f"{v:.4g}" for v in value) + (f" {unit}" if unit else "")
    if isinstance(value, str):
        return value
    if isinstance(value, float) and math.isinf(value):
        return "inf (no limit)" if value > 0 else "-inf"
    text = f"{value:.4g}"
    if isinstance(value, (int, float)) and float(value).is_integer() and abs(value) < 1e9:
        text = str(int(value))
    if unit == "Hz" and value > 0:
        return f"{text} Hz (every {1.0 / value:.4g} s)"
    if unit == "rad":
        return f"{text} rad ({math.degrees(value):.4g}°)"
    return f"{text} {unit}" if unit else text


def field_docs(cls=None):
    """{field: its comment in this file}: the ``#:`` lines above a field and the ``#`` comment on
    it. The comments are the fields' one documentation; --help shows them."""
    import ast
    import inspect
    import io
    import tokenize

    cls = cls or BehaviourParams
    try:
        source = inspect.getsource(cls)
    except (OSError, TypeError):  # no source (frozen install): help without descriptions
        return {}
    comments = {}
    for tok in tokenize.generate_tokens(io.StringIO(source).readline):
        if tok.type == tokenize.COMMENT:
            comments[tok.start[0]] = tok.string
    docs = {}
    body = ast.parse(source).body[0].body
    for node in body:
        if not isinstance(node, ast.AnnAssign) or not isinstance(node.target, ast.Name):
            continue
        above = []
        line = node.lineno - 1
        while comments.get(line, "").startswith("#:"):
            above.insert(0, comments[line][2:].strip())
            line -= 1
        after = [comments[n][1:].strip() for n in range(node.lineno, node.end_lineno + 1)
                 if n in comments and not comments[n].startswith("#:")]
        text = " ".join(above + after).strip()
        if text:
            docs[node.target.id] = text
    return docs


def _help(text):
    return text.replace("%", "%%")  # argparse formats help strings with %


_DOCS: dict | None = None


def _field_doc(name):
    """A field's comment (field_docs), read once and only when help is shown."""
    global _DOCS
    if _DOCS is None:
        _DOCS = field_docs()
    return _DOCS.get(name, "")


class _FieldOption(argparse.Action):
    """A behaviour option (stores its value, as argparse's default action): its help begins with
    its field's comment, read from params.py's source only when help is shown. Reading and
    parsing that source at every start was the costliest part of building `kobot run`'s parser."""

    def __init__(self, option_strings, dest, **kw):
        self.field = dest.removeprefix("bp_")
        super().__init__(option_strings, dest, **kw)

    @property
    def help(self):
        doc = _field_doc(self.field)
        return _help((doc + "; " if doc else "") + (self._help_rest or ""))

    @help.setter
    def help(self, value):
        self._help_rest = value

    def __call__(self, parser, namespace, values, option_string=None):
        setattr(namespace, self.dest, values)


def add_arguments(parser, defaults=None, whose="", action_set_per_arena=False):
    """Add one --option per BehaviourParams field (e.g. --w-max-s 90) to an argparse parser.

    ``defaults`` is the BehaviourParams the command starts from (``for_robot()`` for `kobot run`,
    ``for_simulation`` for `kobot sim`), so --help shows the values that command really uses;
    ``whose`` says so in the group's title ("the robot's"); ``action_set_per_arena``: the
    command derives the action set from its arena (the simulation's), so help says how.
    """
    title = "behaviour parameters (SI units; see controller/behaviours/README.md)"
    if whose:
        title = f"behaviour parameters, with {whose} defaults (SI units; see controller/behaviours/README.md)"
    group = parser.add_argument_group(title)
    defaults = defaults if defaults is not None else BehaviourParams()
    for f in fields(BehaviourParams):
        option = "--" + f.name.replace("_", "-")
        unit = field_unit(f.name)
        default = getattr(defaults, f.name)
        metavar = unit.upper() if unit else "X"
        # each help text is the field's comment (added when help is shown: _FieldOption) and this
        kw = {"action": _FieldOption, "dest": "bp_" + f.name, "default": None}
        if f.name in ("action_lengths_m", "action_angles_rad"):
            if not action_set_per_arena:
                shown = format_value(default, unit)
            elif unit == "m":
                shown = ("the arena's diagonal times "
                         + ", ".join(f"{v:g}" for v in SIM_LENGTH_FRACTIONS))
            else:
                shown = (f"{SIM_ANGLES_DEG[0]:g}..{SIM_ANGLES_DEG[-1]:g}° in "
                         f"{SIM_ANGLES_DEG[1] - SIM_ANGLES_DEG[0]:g}° steps")
            group.add_argument(option, type=_float_list, metavar=f"{metavar},...",
                               help=f"comma-separated {unit} (default {shown})", **kw)
        elif f.name in CHOICES:
            group.add_argument(option, choices=CHOICES[f.name], help=f"default {default}", **kw)
        elif f.name == "n_landmarks":
            group.add_argument(option, type=int, metavar="N", help=f"default {default}", **kw)
        elif f.name == "wait_const" and default is None:
            group.add_argument(option, type=float, metavar=metavar,
                               help=(f"default {format_value(LAB_WAIT_CONST)} with "
                                     f"--wait-formula quadratic, "
                                     f"{format_value(LINEAR_WAIT_CONST)} with linear"), **kw)
        else:
            group.add_argument(option, type=float, metavar=metavar,
                               help=f"default {format_value(default, unit)}", **kw)


def from_args(namespace, base):
    """`base` with every behaviour option given on the command line applied."""
    changes = {}
    for name in BehaviourParams.field_names():
        value = getattr(namespace, "bp_" + name, None)
        if value is not None:
            changes[name] = value
    return base.replace(**changes) if changes else base
