"""Behaviour parameters: the documented defaults, the two action sets, and clear errors."""

from __future__ import annotations

import argparse
import dataclasses
import math

import numpy as np
import pytest

from kobot.controller.behaviours import layout as L
from kobot.controller.behaviours.param_options import add_arguments, from_args
from kobot.controller.behaviours.params import BehaviourParams


def test_the_simulation_action_set_is_four_lengths_of_the_diagonal_by_eleven_angles():
    p = BehaviourParams.for_simulation(2.5, 5.0)
    diagonal = math.hypot(2.5, 5.0)
    assert p.n_actions == 44
    assert p.action(0) == (pytest.approx(0.25 * diagonal), 0.0)
    assert p.action(10) == (pytest.approx(0.25 * diagonal), pytest.approx(math.pi))
    assert p.action(43) == (pytest.approx(diagonal), pytest.approx(math.pi))
    assert [round(math.degrees(a)) for a in p.action_angles_rad] == list(range(0, 181, 18))
    assert p.epsilon_schedule == "decay"  # the reference simulator's schedule


def test_the_robot_action_set_and_the_labs_cue_threshold():
    p = BehaviourParams.for_robot()
    assert p.n_actions == 6
    assert p.action_lengths_m == (1.0, 1.4)
    assert [round(math.degrees(a)) for a in p.action_angles_rad] == [36, 90, 144]
    assert p.cue_threshold == 50.0
    assert p.epsilon_schedule == "cyclic" and p.epsilon_period == 100.0  # the lab's robots


def test_the_q_table_has_a_row_per_landmark_plus_no_landmark_and_starts_unvisited():
    q = BehaviourParams.for_simulation(1.4, 2.8, n_landmarks=6).new_q_table()
    assert q.shape == (7, 44) and np.isnan(q).all()


def test_the_params_record_carries_every_field_by_name():
    p = BehaviourParams.for_robot(w_max_s=60.0, epsilon_schedule="decay", epsilon_start=0.8)
    r = p.to_record()
    assert r.w_max_s == 60.0
    assert r.eps_schedule == L.EPS_DECAY and r.eps0 == 0.8
    assert r.wait_formula == L.WAIT_FORMULA_QUADRATIC
    assert r.wait_const == 25000.0
    assert r.n_actions == 6
    assert r.action_length_m[5] == 1.4
    assert r.action_angle_rad[5] == pytest.approx(math.radians(144))


@pytest.mark.parametrize(
    "change, message",
    [
        ({"alpha": 0.0}, "alpha must be in"),
        ({"u_max_m_s": -0.1}, "u_max_m_s must be a positive number"),
        ({"wait_formula": "cubic"}, "wait_formula must be one of linear, quadratic"),
        ({"epsilon_schedule": "ucb"}, "epsilon_schedule must be one of constant, decay, cyclic, vdbe"),
        ({"turn_min_rad": 5.0}, "must not exceed turn_max_rad"),
        ({"w_max_s": "long"}, "w_max_s must be a number"),
        ({"action_lengths_m": ()}, "at least one value"),
        ({"n_landmarks": 0}, "n_landmarks must be a positive integer"),
    ],
)
def test_bad_parameters_are_refused_with_a_message_that_says_what_is_wrong(change, message):
    with pytest.raises(ValueError, match=message):
        BehaviourParams(**change)


def test_a_config_table_overrides_fields_and_unknown_names_are_listed():
    p = BehaviourParams().with_mapping({"w-max-s": 45.0, "epsilon_schedule": "constant"})
    assert p.w_max_s == 45.0 and p.epsilon_schedule == "constant"
    with pytest.raises(ValueError, match="unknown behaviour parameter.*wmax.*valid names"):
        BehaviourParams().with_mapping({"wmax": 1})


def test_every_field_can_be_set_from_the_command_line():
    parser = argparse.ArgumentParser()
    add_arguments(parser)
    args = parser.parse_args(["--w-max-s", "30", "--wait-formula", "linear",
                              "--action-angles-rad", "0.5,1.5", "--n-landmarks", "4"])
    p = from_args(args, BehaviourParams.for_robot())
    assert p.w_max_s == 30.0 and p.wait_formula == "linear" and p.n_landmarks == 4
    assert p.action_angles_rad == (0.5, 1.5) and p.n_actions == 4
    assert p.cue_threshold == 50.0  # untouched options keep the base's values
    options = {a.dest for a in parser._actions}
    assert {"bp_" + name for name in BehaviourParams.field_names()} <= options


def test_every_number_field_has_physical_bounds_and_robot_facts_come_from_robot_toml():
    from kobot.controller.behaviours import params as bp
    from kobot.protocol.generated.robot import AXLE_M, TRACK_SPEED_MAX_M_S

    numbers = [f.name for f in dataclasses.fields(BehaviourParams)
               if f.name not in bp.CHOICES]
    assert sorted(set(numbers) - set(bp.BOUNDS)) == []
    assert bp.ROBOT_BOUNDS["u_max_m_s"][1] == TRACK_SPEED_MAX_M_S
    assert bp.ROBOT_BOUNDS["omega_max_rad_s"][1] == 2 * TRACK_SPEED_MAX_M_S / AXLE_M
    robot = BehaviourParams.for_robot()
    robot.validate_for_robot()                       # the robot's defaults are within them
    for change in ({"u_max_m_s": 1000.0}, {"omega_max_rad_s": 1e9}, {"kp_heading_per_s": 1e6},
                   {"alpha": 1e-320}, {"w_max_s": 1e7}):
        with pytest.raises(ValueError, match=next(iter(change))):
            BehaviourParams.for_robot(**change)
    for change in ({"u_max_m_s": 0.5}, {"omega_max_rad_s": 3.0}, {"kp_heading_per_s": 25.0}):
        with pytest.raises(ValueError, match="Kobot-T"):
            robot.replace(**change).validate_for_robot()
