"""Parameters and algorithms are declared once: the packed indices come from the dataclass fields,
and every list of algorithms comes from the registry."""

from __future__ import annotations

import ast
import dataclasses
import math
import re
from pathlib import Path

import numpy as np
import pytest

from kobot.controller import packing
from kobot.controller.behaviours import algorithms as A
from kobot.controller.behaviours import layout as L
from kobot.controller.behaviours import params as P
from kobot.controller.behaviours.params import BehaviourParams
from kobot.world import config as WC
from kobot.world.config import WorldConfig

ROOT = Path(__file__).resolve().parents[1]

def _plain_fields(cls):
    """The packed fields whose value is copied as it is (no encode function), in their order."""
    return [f for f in dataclasses.fields(cls)
            if packing.slot_name(f) is not None and packing.encoder(f) is None
            and not any(packing.slot_name(g) == packing.slot_name(f) and packing.encoder(g)
                        for g in dataclasses.fields(cls))]


def _distinct_values(fs, start, step):
    """A different valid-looking value for every field, by its declared type."""
    values = {}
    for k, f in enumerate(fs):
        kind = str(f.type)
        if kind.startswith("bool"):
            values[f.name] = True
        elif kind.startswith("int"):
            values[f.name] = 2 + k
        else:
            values[f.name] = start + step * k
    return values


def test_every_behaviour_field_is_packed_at_its_own_slot():
    """Give every copied field a different value: each must come out in the record's field of
    its slot."""
    fs = _plain_fields(BehaviourParams)
    assert len(fs) >= 20
    values = _distinct_values(fs, 0.5, 0.01)
    # keep the values valid: alpha in (0, 1], turn_min <= turn_max
    values["turn_max_rad"] = 3.0
    r = BehaviourParams.for_robot(**values).to_record()
    for f in fs:
        assert getattr(r, packing.slot_name(f).lower()) == values[f.name], f.name


def test_the_record_has_a_field_per_slot_then_the_actions():
    assert P.record_dtype().names == tuple(n.lower() for n in P.PARAM_SLOTS) + (
        "action_length_m", "action_angle_rad")
    assert P.BehaviourRecord._fields == P.record_dtype().names
    r = BehaviourParams.for_robot().to_record()
    assert r.n_actions == 6 and list(r.action_length_m) == [1.0, 1.0, 1.0, 1.4, 1.4, 1.4]
    c = BehaviourParams.for_robot().to_record(compiled=True)
    assert all(getattr(c, name) == getattr(r, name) for name in P.RECORD_FIELDS)
    assert list(c.action_length_m[:6]) == list(r.action_length_m)
    assert list(c.action_length_m[6:]) == [0.0] * (P.MAX_ACTIONS - 6)


def test_choice_fields_pack_their_codes():
    p = BehaviourParams.for_robot(avoid_force="linear", wait_formula="linear",
                                  epsilon_schedule="constant", epsilon=0.3, epsilon_start=0.9,
                                  q_first_update="reward", wait_on_arrival=0.0).to_record()
    assert p.avoid_quadratic == 0.0
    assert p.wait_formula == L.WAIT_FORMULA_LINEAR
    assert p.wait_const == pytest.approx(math.sqrt(25000.0))
    assert p.eps_schedule == L.EPS_CONSTANT
    assert p.eps0 == 0.3  # the constant schedule packs epsilon ...
    p = BehaviourParams.for_robot(epsilon_schedule="decay", epsilon=0.3, epsilon_start=0.9).to_record()
    assert p.eps0 == 0.9  # ... the decaying one its start
    assert p.wait_on_arrival == 1.0


def test_a_new_field_is_all_a_new_parameter_needs():
    """A field added to the dataclass gets a slot and is packed, with nothing else edited."""

    @dataclasses.dataclass(frozen=True)
    class WithExtra(BehaviourParams):
        stall_timeout_s: float = 7.25

    slots = packing.slot_layout(WithExtra, extra=("N_ACTIONS",))
    assert slots["STALL_TIMEOUT_S"] == P.PARAM_SLOTS["N_ACTIONS"]  # after the existing fields
    assert slots["N_ACTIONS"] == P.PARAM_SLOTS["N_ACTIONS"] + 1
    out = np.zeros(len(slots))
    packing.pack_fields(WithExtra(), out, slots)
    assert out[slots["STALL_TIMEOUT_S"]] == 7.25
    # the existing fields keep their places
    for name, index in P.PARAM_SLOTS.items():
        if name != "N_ACTIONS":
            assert slots[name] == index


def test_step_functions_read_only_record_fields_that_exist():
    used = set()
    for path in (ROOT / "controller" / "behaviours").glob("*.py"):
        if path.name not in ("params.py", "param_options.py"):
            used |= set(re.findall(r"\bparams\.(?!py\b)([a-z][a-z0-9_]*)\b", path.read_text()))
    assert used, "the scan sees the step functions' reads"
    missing = sorted(name for name in used if name not in P.record_dtype().names)
    assert not missing


def test_world_fields_are_packed_at_their_slots():
    fs = _plain_fields(WorldConfig)
    values = _distinct_values(fs, 0.02, 0.001)
    values.update(arena_width_m=1.4, arena_height_m=2.8)
    cfg = WorldConfig(**values)
    p = cfg.pack()
    for f in fs:
        assert p[getattr(WC, "P_" + packing.slot_name(f))] == values[f.name], f.name
    assert p[WC.P_CUE_X_M] == 0.7 and p[WC.P_CUE_Y_M] == 1.4  # the centre by default
    assert p[WC.P_N_LANDMARKS] == 6
    assert sorted(WC.WORLD_INDICES.values()) == list(range(WC.P_LM_BASE))
    assert p.shape == (WC.P_LM_BASE + WC.LM_STRIDE * 6,)


# ---------------------------------------------------------------------- the algorithm registry
def test_layout_codes_are_the_registry_codes():
    for a in A.ALGORITHMS:
        assert getattr(A, "ALGO_" + a.name.upper()) == a.code
        assert A.ALGO_SHARES[a.code] == a.shares
        assert A.algorithm("SRLA").shares and not A.algorithm("rla").shares
    assert A.thesis_order({"beeclust": 0, "srla": 0, "lba": 0}) == ["srla", "beeclust"]
    with pytest.raises(ValueError, match="choose one of beeclust, lba, rla, srla"):
        A.algorithm("pso")


def _choices(argv_prefix, dest="algo"):
    from kobot.cli.main import build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command").choices[argv_prefix]
    return tuple(next(a for a in sub._actions if a.dest == dest).choices)


@pytest.mark.parametrize("command", ["run", "sim"])
def test_command_line_choices_are_the_registry(command):
    assert _choices(command) == A.ALGO_NAMES


def test_no_other_list_of_algorithm_names_in_the_source():
    """A tuple, list, set or dict literal naming two or more algorithms is a second list."""
    names = set(A.ALGO_NAMES)
    offenders = []
    for folder in ("cli", "controller", "emulator", "sim", "experiments"):
        for path in (ROOT / folder).rglob("*.py"):
            if path.name == "algorithms.py" and path.parent.name == "behaviours":
                continue
            tree = ast.parse(path.read_text(), str(path))
            for node in ast.walk(tree):
                if isinstance(node, (ast.Tuple, ast.List, ast.Set)):
                    items = node.elts
                elif isinstance(node, ast.Dict):
                    items = [k for k in node.keys if k is not None]
                else:
                    continue
                hits = {e.value for e in items if isinstance(e, ast.Constant) and e.value in names}
                if len(hits) >= 2:
                    offenders.append(f"{path.relative_to(ROOT)}:{node.lineno}")
    assert not offenders, "algorithm names listed outside the registry: " + ", ".join(offenders)
