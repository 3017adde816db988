"""Behaviour parameters: one documented dataclass, and the typed record the step functions read.

SI units throughout (m, s, rad). Every point where the source is ambiguous is a field here with
its default and the reason in README.md. Build with ``BehaviourParams.for_simulation(w, h)`` (the
thesis' simulation action set for that arena) or ``BehaviourParams.for_robot()`` (the real-robot
set and the lab's cue threshold); override anything with keyword arguments, ``from_mapping``
(a TOML table) or ``add_arguments``/``from_args`` (argparse).
"""

from __future__ import annotations

import dataclasses
import math
from collections import namedtuple
from dataclasses import dataclass, fields

from kobot.controller.packing import pack_fields, packed, slot_layout, unpacked
from kobot.protocol.generated.robot import AXLE_M, TRACK_SPEED_MAX_M_S

# --- codes of the choice-valued parameters (read by the compiled step functions through layout)
WAIT_FORMULA_LINEAR = 0  # w = w_max * I / (I + c)       (the source's listing)
WAIT_FORMULA_QUADRATIC = 1  # w = w_max * I^2 / (I^2 + c)  (the lab's robot code, c = 25000)

EPS_CONSTANT = 0
EPS_DECAY = 1
EPS_CYCLIC = 2
EPS_VDBE = 3  # value-difference based: one epsilon per state, lowered as its Q values settle

# What the cyclic and decay schedules count (nu).
EPS_COUNT_ACTIONS = 0  # actions started at a landmark
EPS_COUNT_UPDATES = 1  # Q-table updates (the reference simulator's epoch)

# SRLA's sharing rule: who merges tables with whom, and how.
SHARE_PAIR_MAX_AT_WAIT = 0  # the thesis: two robots that start waiting together, entry-wise max
SHARE_CUE_MAX_ALL = 1  # the simulator at b61e1d7: every step, all robots on the cue, max of all
SHARE_MEET_AVERAGE = 2  # the simulator's talk at 03d9b2e: a pair that meets averages its tables

Q_FIRST_FROM_ZERO = 0  # first update of an unvisited entry: Q = (1 - alpha) * 0 + alpha * r
Q_FIRST_TAKE_REWARD = 1  # first update of an unvisited entry: Q = r

# Names the CLI and config files use for them.
EPS_SCHEDULE_NAMES = {"constant": EPS_CONSTANT, "decay": EPS_DECAY, "cyclic": EPS_CYCLIC,
                      "vdbe": EPS_VDBE}
EPS_COUNT_NAMES = {"actions": EPS_COUNT_ACTIONS, "updates": EPS_COUNT_UPDATES}
SHARING_RULE_NAMES = {"pair-max-at-wait": SHARE_PAIR_MAX_AT_WAIT, "cue-max-all": SHARE_CUE_MAX_ALL,
                      "meet-average": SHARE_MEET_AVERAGE}
#: the most Q-table rows (landmarks + 1) VDBE keeps an epsilon for (in the behaviour state)
VDBE_MAX_STATES = 16
#: the most landmarks LBA keeps a vector for with lba_vector_per_landmark (in the behaviour state)
LBA_MAX_LANDMARKS = 16
WAIT_FORMULA_NAMES = {"linear": WAIT_FORMULA_LINEAR, "quadratic": WAIT_FORMULA_QUADRATIC}
Q_FIRST_NAMES = {"zero": Q_FIRST_FROM_ZERO, "reward": Q_FIRST_TAKE_REWARD}
AVOID_FORCE_NAMES = ("quadratic", "linear")

# The lab's robot code: w = w_max I^2 / (I^2 + 25000).
LAB_WAIT_CONST = 25000.0
# For the listing's w = w_max I / (I + I_c) the source gives no I_c; sqrt(25000) ~ 158 makes both
# formulas wait w_max / 2 at the same intensity, so switching formula keeps the cue's "middle".
LINEAR_WAIT_CONST = math.sqrt(LAB_WAIT_CONST)

SIM_LENGTH_FRACTIONS = (0.25, 0.5, 0.75, 1.0)  # times the arena diagonal
SIM_ANGLES_DEG = tuple(float(a) for a in range(0, 181, 18))  # 0, 18, ..., 180: 11 angles
ROBOT_LENGTHS_M = (1.0, 1.4)
ROBOT_ANGLES_DEG = (36.0, 90.0, 144.0)


def simulation_action_set(arena_width_m, arena_height_m):
    """(lengths_m, angles_rad) of the thesis' simulation: diagonal x {1/4..1} x 0..180 deg / 18."""
    if not (arena_width_m > 0 and arena_height_m > 0):
        raise ValueError(
            f"arena must be positive, got {arena_width_m} x {arena_height_m} m: pass WIDTHxHEIGHT in m"
        )
    diagonal = math.hypot(arena_width_m, arena_height_m)
    return (
        tuple(f * diagonal for f in SIM_LENGTH_FRACTIONS),
        tuple(math.radians(a) for a in SIM_ANGLES_DEG),
    )


def robot_action_set():
    """(lengths_m, angles_rad) used on the real robots: {1, 1.4} m x {36, 90, 144} deg."""
    return ROBOT_LENGTHS_M, tuple(math.radians(a) for a in ROBOT_ANGLES_DEG)


# --- physical bounds of every number (the registry `validate` and `validate_for_robot` read) ---
# (low, high, why). Everywhere (simulations included): no value a Kobot-T, or the thesis'
# simulators' stand-ins for one, can have lies outside these; a value outside is a typo or an
# attack (`kobot swarm set u_max_m_s=1000`), never a setting. inf is allowed where the docs say
# so (ranges, the action deadline); NaN never. Robot facts come from protocol/robot.toml.
_TWO_TURNS_RAD = 4.0 * math.pi
#: the turn rate of the differential drive at full track speed, opposite directions
ROBOT_TURN_RATE_MAX_RAD_S = 2.0 * TRACK_SPEED_MAX_M_S / AXLE_M
#: the robot's heading loop runs at 10 Hz: K_p dt < 2 or the discrete loop oscillates
ROBOT_KP_HEADING_MAX_PER_S = 2.0 / 0.1
BOUNDS = {
    "u_max_m_s": (0.0, 10.0, "a speed of m/s, not km/h"),
    "omega_max_rad_s": (0.0, 1e6, "1e6 is the simulators' 'no turn-rate limit'"),
    "kp_heading_per_s": (0.0, 1e3, "a gain per second"),
    "avoid_range_m": (0.0, math.inf, "a range (inf: everything)"),
    "avoid_desired_m": (0.0, 10.0, "a distance in an arena of metres"),
    "avoid_beta": (0.0, 1e3, "a force weight"),
    "avoid_gamma": (0.0, 100.0, "an exponent of cos(e)"),
    "encounter_range_m": (0.0, math.inf, "a range (inf: every robot the RnB board reports)"),
    "encounter_cooldown_s": (0.0, 3600.0, "at most an experiment's hour"),
    "cue_threshold": (-1.0, 255.0, "a floor intensity, 0..255"),
    "w_max_s": (0.0, 3600.0, "a wait within an experiment's hour"),
    "wait_const": (0.0, 1e9, "the wait formula's constant, of intensity (squared) units"),
    "turn_min_rad": (-_TWO_TURNS_RAD, _TWO_TURNS_RAD, "an angle within two turns"),
    "turn_max_rad": (-_TWO_TURNS_RAD, _TWO_TURNS_RAD, "an angle within two turns"),
    "turn_tol_rad": (0.0, math.pi, "a heading error"),
    "walk_turn_rate_hz": (0.0, 100.0, "a rate below the controller's"),
    "alpha": (1e-6, 1.0, "a learning rate: below 1e-6 nothing is learnt within an hour"),
    "epsilon": (0.0, 1.0, "a probability"),
    "epsilon_start": (0.0, 1.0, "a probability"),
    "epsilon_decay": (0.0, 1.0, "a factor per landmark change"),
    "epsilon_period": (0.0, 1e9, "a count of landmark changes"),
    "epsilon_min": (0.0, 1.0, "a probability"),
    "action_lengths_m": (0.0, 100.0, "a move within an arena"),
    "action_angles_rad": (-_TWO_TURNS_RAD, _TWO_TURNS_RAD, "an angle within two turns"),
    "n_landmarks": (1, 4095, "a Q-table of at most 4096 rows (the state file's limit)"),
    "hit_range_m": (0.0, math.inf, "a range (0: no hit rule)"),
    "arrive_tol_m": (0.0, 10.0, "a distance in an arena"),
    "action_timeout_factor": (0.0, math.inf, "a factor (inf: no deadline)"),
    "action_timeout_extra_s": (0.0, 3600.0, "at most an experiment's hour"),
    "no_landmark_action_s": (0.0, 3600.0, "at most an experiment's hour"),
    "wait_on_arrival": (0.0, 1.0, "a switch"),
    "forget_landmark_out_of_view": (0.0, 1.0, "a switch"),
    "q_greedy_empty_as_zero": (0.0, 1.0, "a switch"),
    "turn_and_move": (0.0, 1.0, "a switch"),
    "wait_when_blocked": (0.0, 1.0, "a switch"),
    "turn_away_in_range": (0.0, 1.0, "a switch"),
    "encounter_pair_flags": (0.0, 1.0, "a switch"),
    "encounter_pair_flags_multi": (0.0, 1.0, "a switch"),
    "goto_aim_once": (0.0, 1.0, "a switch"),
    "act_on_any_landmark": (0.0, 1.0, "a switch"),
    "vdbe_sigma": (0.0, 1e6, "a Q-value difference scale (values are -1..255)"),
    "lba_vector_per_landmark": (0.0, 1.0, "a switch"),
    "lba_drive_straight": (0.0, 1.0, "a switch"),
    "lba_forget_after_hits": (0.0, 1e6, "a count of hits (0: never forget)"),
    "lba_aim_on_meeting": (0.0, 1.0, "a switch"),
}
#: tighter bounds where a parameter is a fact of the Kobot-T (`kobot run`, its configs, `kobot
#: swarm set`): what the tracks can do (protocol/robot.toml)
ROBOT_BOUNDS = {
    "u_max_m_s": (0.0, TRACK_SPEED_MAX_M_S,
                  "the tracks' top speed (protocol/robot.toml track_speed_max_m_s)"),
    "omega_max_rad_s": (0.0, ROBOT_TURN_RATE_MAX_RAD_S,
                        "2 x track_speed_max_m_s / axle_m, the tracks' top turn rate"),
    "kp_heading_per_s": (0.0, ROBOT_KP_HEADING_MAX_PER_S,
                         "K_p dt < 2 at the 10 Hz control loop, else the heading oscillates"),
}


def _check_bounds(params, table, where: str = "") -> None:
    for name, (lo, hi, why) in table.items():
        value = getattr(params, name)
        if value is None:
            continue
        values = value if isinstance(value, tuple) else (value,)
        for v in values:
            # lo is exclusive for the positive quantities (validate requires > 0 there)
            if not (lo <= v <= hi) or (lo == 0.0 and v == 0.0 and name in _POSITIVE):
                raise ValueError(f"behaviour parameter {name} = {v!r} is outside "
                                 f"{'(' if name in _POSITIVE else '['}{lo:g}, {hi:g}]"
                                 f"{where}: {why}")


def check_value(name: str, value, robot: bool = True) -> None:
    """ValueError naming the bound when one number given for ``name`` (e.g. by `kobot swarm
    set`) lies outside the registry's bounds (and the Kobot-T's, with ``robot``)."""
    class _One:
        pass

    one = _One()
    setattr(one, name, tuple(value) if isinstance(value, (list, tuple)) else value)
    for table, where in ((BOUNDS, ""), (ROBOT_BOUNDS if robot else {}, " on a Kobot-T")):
        if name in table:
            _check_bounds(one, {name: table[name]}, where)


_POSITIVE = {"u_max_m_s", "omega_max_rad_s", "kp_heading_per_s", "avoid_desired_m", "w_max_s",
             "epsilon_period", "arrive_tol_m", "action_timeout_factor", "wait_const",
             "vdbe_sigma", "action_lengths_m"}


def _number(name, value):
    try:
        return float(value)
    except (TypeError, ValueError):
        raise ValueError(f"behaviour parameter {name} must be a number, got {value!r}") from None


CHOICES = {
    "avoid_force": AVOID_FORCE_NAMES,
    "wait_formula": tuple(WAIT_FORMULA_NAMES),
    "epsilon_schedule": tuple(EPS_SCHEDULE_NAMES),
    "q_first_update": tuple(Q_FIRST_NAMES),
    "epsilon_counts": tuple(EPS_COUNT_NAMES),
    "sharing_rule": tuple(SHARING_RULE_NAMES),
}


@dataclass(frozen=True)
class BehaviourParams:
    """Parameters of every behaviour (unused ones are ignored by the algorithms that don't need them)."""

    # --- driving
    u_max_m_s: float = 0.12  # top linear speed on 5 V
    omega_max_rad_s: float = 0.8  # turn rate limit used in the experiments
    #: omega = K_p e; K_p dt < 1 at dt = 0.512 s, so no overshoot
    kp_heading_per_s: float = 1.5
    # --- obstacle avoidance (virtual force)
    avoid_range_m: float = 0.3  # obstacles closer than this push
    avoid_desired_m: float = 0.3  # sigma_d, also the normaliser C = sigma_d^2 (or sigma_d)
    avoid_beta: float = 20.0  # > N = 8 so that one obstacle dead ahead can turn the robot round
    avoid_gamma: float = 1.0  # u = cos(e)^gamma u_max
    #: "quadratic" (ToF-like) or "linear" sensor form
    avoid_force: str = packed("quadratic", slot="AVOID_QUADRATIC",
                              encode=lambda p: 1.0 if p.avoid_force == "quadratic" else 0.0)
    # --- encounters (BEECLUST)
    encounter_range_m: float = math.inf  # every robot the RnB board reports is met
    encounter_cooldown_s: float = 3.0  # after a turn-away, ~0.36 m of travel before meeting again
    cue_threshold: float = 0.0  # on the cue when floor intensity (0..255) > this (source: I > 0)
    w_max_s: float = 90.0  # longest wait on the cue (at full intensity)
    #: the lab's robot code; "linear" is the source's listing
    wait_formula: str = packed("quadratic", encode=lambda p: WAIT_FORMULA_NAMES[p.wait_formula])
    #: None: 25000 (quadratic) or sqrt(25000) (linear)
    wait_const: float | None = packed(None, encode=lambda p: p.wait_const_value)
    turn_min_rad: float = 0.5 * math.pi  # turn-away angle phi_o + U[min, max]: the listing's range
    turn_max_rad: float = 1.5 * math.pi  # upper end of that range
    turn_tol_rad: float = 0.1  # a turn ends this close to its target heading
    walk_turn_rate_hz: float = 1.0 / 30.0  # spontaneous random-walk turns (0: straight walk)
    # --- learning (RLA, SRLA)
    alpha: float = 0.1  # learning rate
    #: "constant", "decay", "cyclic" or "vdbe" (for_simulation: decay)
    epsilon_schedule: str = packed("cyclic", slot="EPS_SCHEDULE",
                                   encode=lambda p: EPS_SCHEDULE_NAMES[p.epsilon_schedule])
    #: the constant schedule's value
    epsilon: float = packed(0.1, slot="EPS0", encode=lambda p: p.epsilon0)
    epsilon_start: float = packed(1.0, slot="EPS0")  # the decay (and vdbe) schedule's first value
    epsilon_decay: float = packed(0.999, slot="EPS_DECAY")  # per landmark change
    #: p of the cyclic schedule, in landmark changes
    epsilon_period: float = packed(100.0, slot="EPS_PERIOD")
    epsilon_min: float = packed(0.0, slot="EPS_MIN")  # floor under every schedule
    #: unvisited entry's first update: from 0 ("zero") or = r ("reward")
    q_first_update: str = packed("zero", slot="Q_FIRST",
                                 encode=lambda p: Q_FIRST_NAMES[p.q_first_update])
    action_lengths_m: tuple = unpacked(ROBOT_LENGTHS_M)  # the actions' move lengths
    #: the actions' angles from the wall (pi/2: straight along the marker's normal)
    action_angles_rad: tuple = unpacked(default_factory=lambda: robot_action_set()[1])
    n_landmarks: int = unpacked(6)  # landmarks (Q-table states, plus "none")
    hit_range_m: float = 0.06  # obstacle this close during an action: r = -1 (sim sensing range; 0: none)
    arrive_tol_m: float = 0.05  # an action's target is reached this close
    action_timeout_factor: float = 2.0  # deadline = factor * distance / u_max + extra
    action_timeout_extra_s: float = 20.0  # room for the turns of the heading controller
    #: > 0: act from the "no landmark" state after this long
    no_landmark_action_s: float = packed(0.0, slot="NO_LM_ACTION_S")
    #: an RLA action / LBA return ending on the cue waits there (0: no)
    wait_on_arrival: float = packed(1.0, encode=lambda p: 1.0 if p.wait_on_arrival else 0.0)
    #: 1: seeing no landmark is a state change (the 7th "no landmark" state), so the landmark the
    #: last action started from may be acted on again once it was out of view (0: never again
    #: until another landmark was used)
    forget_landmark_out_of_view: float = packed(
        1.0, slot="FORGET_LM", encode=lambda p: 1.0 if p.forget_landmark_out_of_view else 0.0)
    #: the greedy choice over a row with empty (never visited) entries: 0 skips them and breaks
    #: equal best values at random; 1 counts an empty entry as 0 and takes the lowest index among
    #: equal best values (the reference simulator: a table of zeros and numpy's argmax)
    q_greedy_empty_as_zero: float = packed(0.0, slot="Q_GREEDY_ZERO")
    # --- rules of the reference simulator (github arash-sadeghi/RLA, HEADER.py at b61e1d7 = H),
    # each off by default; docs/design/fidelity.md says which profile uses which
    #: 1: a turn is made within its step and the robot moves on at once (command omega = K_p e
    #: with u_max); exact with the world's instant_turns, K_p = 1/dt and no turn-rate limit (H:621)
    turn_and_move: float = packed(0.0, encode=lambda p: 1.0 if p.turn_and_move else 0.0)
    #: 1: a robot whose move was not made (the world's blocked moves) waits as after a meeting,
    #: w(I) on the cue and none off it, then turns away (H:643-645, aggregate(forced=True))
    wait_when_blocked: float = packed(0.0, encode=lambda p: 1.0 if p.wait_when_blocked else 0.0)
    #: 1: when a wait ends the robot turns away from the robot in range with the highest ID (the
    #: simulator's last pair) by its bearing + U[turn_min, turn_max], keeping the meeting's turn
    #: when none is in range (H:266-267, H:389-407); 0: from the partner, as decided at the meeting
    turn_away_in_range: float = packed(0.0, encode=lambda p: 1.0 if p.turn_away_in_range else 0.0)
    #: 1: an action sets the heading at the target once and drives straight on (no re-aiming, so
    #: a robot turned off course by a wait goes on until a wall or a meeting ends it, H:686-705);
    #: a wait does not end it; 0: steer to the target every step
    goto_aim_once: float = packed(0.0, encode=lambda p: 1.0 if p.goto_aim_once else 0.0)
    #: 1: an action starts from any landmark in view whenever none runs, the one just used
    #: included (H:452-457); 0: see forget_landmark_out_of_view
    act_on_any_landmark: float = packed(0.0, encode=lambda p: 1.0 if p.act_on_any_landmark else 0.0)
    #: what nu of the cyclic / decay schedules counts: "actions" started at a landmark, or Q
    #: "updates" (the simulator's epoch, H:761-764)
    epsilon_counts: str = packed("actions", encode=lambda p: EPS_COUNT_NAMES[p.epsilon_counts])
    #: VDBE's sigma (the simulator's PRMparameter): eps_s <- d f + (1 - d) eps_s after each update
    #: of state s, f = (1 - e)/(1 + e), e = exp(-|dQ|/sigma), d = 1/n_actions (H:747-756)
    vdbe_sigma: float = 50.0
    #: SRLA's sharing rule: "pair-max-at-wait" (the thesis), "cue-max-all" (b61e1d7: every step
    #: all robots on the cue take the entry-wise max of all their tables, H:459-472) or
    #: "meet-average" (03d9b2e's talk: a pair that meets averages its tables, both keep the
    #: smaller epsilon)
    sharing_rule: str = packed("pair-max-at-wait",
                               encode=lambda p: SHARING_RULE_NAMES[p.sharing_rule])
    #: 1: the cooldown holds for the pair only (the simulator's flagsR with collisionDelay 1,
    #: H:360-386): after the turn-away the robot last met is not met for encounter_cooldown_s,
    #: every other robot is; a pair waiting together re-meets every second step (H:360-373), so
    #: its flag is set when the wait ends an even number of steps after the meeting and the
    #: partner is still in range, else clear. 0: for encounter_cooldown_s nobody is met
    encounter_pair_flags: float = packed(0.0, encode=lambda p: 1.0 if p.encounter_pair_flags else 0.0)
    #: 1 (with encounter_pair_flags): the flags are the simulator's, one per pair (b61e1d7 H:46,
    #: H:277-293, H:360-386): a robot meets every robot in range it holds no flag for, all at once,
    #: and flags each (so a robot met by two at once holds two, and both partners hold the pair's),
    #: turning from the one with the highest ID (the pair the simulator applies last); it goes on
    #: meeting newcomers while it waits (they turn it); when the wait ends each flag follows its
    #: pair's parity and it turns from the highest-ID robot in range it holds no flag for
    #: (H:264-269, H:389-407). 0: one flag, for the robot met (the nearest)
    encounter_pair_flags_multi: float = packed(
        0.0, encode=lambda p: 1.0 if p.encounter_pair_flags_multi else 0.0)
    #: 1: LBA keeps one cue vector per landmark: seeing a landmark that has none makes the robot
    #: want one, learnt (the robot's position relative to the last landmark seen) when it meets a
    #: robot on the cue with no landmark in view (03d9b2e H:656-696, b61e1d7 H:505-545); 0: one
    #: memory, refreshed at every cue entry
    lba_vector_per_landmark: float = packed(
        0.0, encode=lambda p: 1.0 if p.lba_vector_per_landmark else 0.0)
    #: 1: an LBA return heads once for the landmark + its vector and drives straight on, with no
    #: arrival: the cue does not end it, a meeting or a hit does (03d9b2e H:665-677, H:419-434,
    #: H:488-490); 0: drive to the spot by odometry, the return ending on the cue
    lba_drive_straight: float = packed(0.0, encode=lambda p: 1.0 if p.lba_drive_straight else 0.0)
    #: > 0: a landmark's LBA memory is forgotten once the returns from it have hit a wall this many
    #: times in all (the count is never reset: the simulator's Etol = 4, 03d9b2e H:140,
    #: H:488-494); 0: never forgotten
    lba_forget_after_hits: float = 0.0
    #: 1 (with lba_vector_per_landmark): every meeting ends the return, and a robot that met one
    #: while it sees a landmark with a vector aims at it in that same step, waiting or not: the
    #: aim replaces the turn-away of a robot that walks on, and a waiting robot's return is armed
    #: to run from the wait's end (03d9b2e H:419-422, H:431-434 reset checkArrived at every
    #: meeting; H:665-677 aims any robot with it reset; b61e1d7 H:282-285, H:294-297, H:514-526);
    #: 0: the return starts on the next free step after the turn-away, and not while waiting
    lba_aim_on_meeting: float = packed(0.0, encode=lambda p: 1.0 if p.lba_aim_on_meeting else 0.0)

    def __post_init__(self):
        # Values from TOML or a caller may be ints or strings: coerce each field to its kind
        # once here, with an error naming the field, so validate() compares numbers.
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name in ("action_lengths_m", "action_angles_rad"):
                value = tuple(_number(f.name, v) for v in value)
            elif f.name in CHOICES:
                value = str(value)
            elif f.name == "wait_const" and value is None:
                continue
            elif f.name == "n_landmarks":
                value = _number(f.name, value)
                if not value.is_integer():
                    raise ValueError(f"n_landmarks must be a positive integer, got {value}")
                value = int(value)
            else:
                value = _number(f.name, value)
            object.__setattr__(self, f.name, value)
        self.validate()

    # --- construction -------------------------------------------------------------------------
    @classmethod
    def for_simulation(cls, arena_width_m, arena_height_m, **overrides):
        lengths, angles = simulation_action_set(arena_width_m, arena_height_m)
        # The reference simulator's decaying epsilon (x 0.999 per landmark change from 1): long
        # simulated runs settle on their best actions, where the cyclic schedule would keep
        # exploring half of the time on average.
        values = {"action_lengths_m": lengths, "action_angles_rad": angles,
                  "epsilon_schedule": "decay"}
        values.update(overrides)
        return cls(**values)

    @classmethod
    def for_robot(cls, **overrides):
        lengths, angles = robot_action_set()
        values = {
            "action_lengths_m": lengths,
            "action_angles_rad": angles,
            "cue_threshold": 50.0,  # the lab's robots: I >= 50 of 255
        }
        values.update(overrides)
        return cls(**values)

    def replace(self, **changes):
        return dataclasses.replace(self, **changes)

    @classmethod
    def field_names(cls):
        return tuple(f.name for f in fields(cls))

    def with_mapping(self, mapping):
        """A copy with the entries of `mapping` (e.g. a TOML [behaviour] table) applied."""
        names = self.field_names()
        unknown = sorted(k for k in mapping if k.replace("-", "_") not in names)
        if unknown:
            raise ValueError(
                f"unknown behaviour parameter(s) {', '.join(unknown)}; valid names: {', '.join(names)}"
            )
        return self.replace(**{k.replace("-", "_"): v for k, v in mapping.items()})

    # --- checks ---------------------------------------------------------------------------------
    def validate_for_robot(self):
        """``validate``, and the Kobot-T's own limits (``ROBOT_BOUNDS``: top speed and turn
        rate from protocol/robot.toml): what `kobot run` and `kobot swarm set` accept."""
        self.validate()
        _check_bounds(self, ROBOT_BOUNDS, " on a Kobot-T")

    def validate(self):
        def need(ok, what):
            if not ok:
                raise ValueError(f"behaviour parameter {what}")

        for name in ("u_max_m_s", "omega_max_rad_s", "kp_heading_per_s", "avoid_desired_m",
                     "w_max_s", "epsilon_period", "arrive_tol_m"):
            value = getattr(self, name)
            need(value > 0 and math.isfinite(value), f"{name} must be a positive number, got {value}")
        need(self.action_timeout_factor > 0,  # inf: no deadline
             f"action_timeout_factor must be > 0 (inf: no deadline), got {self.action_timeout_factor}")
        for name in ("avoid_range_m", "encounter_range_m", "hit_range_m"):
            value = getattr(self, name)
            need(value >= 0 and not math.isnan(value), f"{name} must be >= 0 (inf allowed), got {value}")
        for name in ("avoid_beta", "avoid_gamma", "encounter_cooldown_s", "turn_tol_rad",
                     "walk_turn_rate_hz", "action_timeout_extra_s", "no_landmark_action_s"):
            value = getattr(self, name)
            need(value >= 0 and math.isfinite(value), f"{name} must be >= 0, got {value}")
        need(math.isfinite(self.cue_threshold), f"cue_threshold must be finite, got {self.cue_threshold}")
        need(self.turn_min_rad <= self.turn_max_rad,
             f"turn_min_rad ({self.turn_min_rad}) must not exceed turn_max_rad ({self.turn_max_rad})")
        need(0 < self.alpha <= 1, f"alpha must be in (0, 1], got {self.alpha}")
        for name in ("epsilon", "epsilon_start", "epsilon_decay", "epsilon_min"):
            value = getattr(self, name)
            need(0 <= value <= 1, f"{name} must be in [0, 1], got {value}")
        need(self.avoid_force in AVOID_FORCE_NAMES,
             f"avoid_force must be one of {', '.join(AVOID_FORCE_NAMES)}, got {self.avoid_force!r}")
        need(self.wait_formula in WAIT_FORMULA_NAMES,
             f"wait_formula must be one of {', '.join(WAIT_FORMULA_NAMES)}, got {self.wait_formula!r}")
        need(self.epsilon_schedule in EPS_SCHEDULE_NAMES,
             f"epsilon_schedule must be one of {', '.join(EPS_SCHEDULE_NAMES)}, "
             f"got {self.epsilon_schedule!r}")
        need(self.epsilon_counts in EPS_COUNT_NAMES,
             f"epsilon_counts must be one of {', '.join(EPS_COUNT_NAMES)}, got {self.epsilon_counts!r}")
        need(self.sharing_rule in SHARING_RULE_NAMES,
             f"sharing_rule must be one of {', '.join(SHARING_RULE_NAMES)}, got {self.sharing_rule!r}")
        need(self.vdbe_sigma > 0 and math.isfinite(self.vdbe_sigma),
             f"vdbe_sigma must be a positive number, got {self.vdbe_sigma}")
        if self.epsilon_schedule == "vdbe":
            need(self.n_landmarks + 1 <= VDBE_MAX_STATES,
                 f"n_landmarks must be at most {VDBE_MAX_STATES - 1} with epsilon_schedule vdbe "
                 f"(one epsilon per state), got {self.n_landmarks}")
        if self.lba_vector_per_landmark:
            need(self.n_landmarks <= LBA_MAX_LANDMARKS,
                 f"n_landmarks must be at most {LBA_MAX_LANDMARKS} with lba_vector_per_landmark "
                 f"(one vector per landmark), got {self.n_landmarks}")
        need(self.q_first_update in Q_FIRST_NAMES,
             f"q_first_update must be one of {', '.join(Q_FIRST_NAMES)}, got {self.q_first_update!r}")
        if self.wait_const is not None:
            need(self.wait_const > 0, f"wait_const must be positive, got {self.wait_const}")
        need(len(self.action_lengths_m) > 0 and len(self.action_angles_rad) > 0,
             "action_lengths_m and action_angles_rad must each list at least one value")
        need(all(v > 0 and math.isfinite(v) for v in self.action_lengths_m),
             f"action_lengths_m must be positive, got {self.action_lengths_m}")
        need(all(math.isfinite(v) for v in self.action_angles_rad),
             f"action_angles_rad must be finite, got {self.action_angles_rad}")
        need(self.n_actions <= MAX_ACTIONS,
             f"action_lengths_m x action_angles_rad must make at most {MAX_ACTIONS} actions, "
             f"got {len(self.action_lengths_m)} x {len(self.action_angles_rad)}")
        need(int(self.n_landmarks) == self.n_landmarks and self.n_landmarks >= 1,
             f"n_landmarks must be a positive integer, got {self.n_landmarks}")
        _check_bounds(self, BOUNDS)   # and every number within its physical bounds

    # --- what the step functions see -------------------------------------------------------------
    @property
    def n_actions(self):
        return len(self.action_lengths_m) * len(self.action_angles_rad)

    @property
    def n_states(self):
        """Landmarks plus the "no landmark" state."""
        return int(self.n_landmarks) + 1

    @property
    def wait_const_value(self):
        if self.wait_const is not None:
            return float(self.wait_const)
        return LAB_WAIT_CONST if self.wait_formula == "quadratic" else LINEAR_WAIT_CONST

    def action(self, index):
        """(length_m, angle_rad) of action `index`: lengths outer, angles inner."""
        n_angles = len(self.action_angles_rad)
        return self.action_lengths_m[index // n_angles], self.action_angles_rad[index % n_angles]

    @property
    def epsilon0(self):
        """The packed starting epsilon: `epsilon` for the constant schedule, else `epsilon_start`."""
        if EPS_SCHEDULE_NAMES[self.epsilon_schedule] == EPS_CONSTANT:
            return self.epsilon
        return self.epsilon_start

    def new_q_table(self):
        """A Q-table with every entry unvisited (NaN), shape (n_states, n_actions)."""
        import numpy as np

        return np.full((self.n_states, self.n_actions), np.nan)

    def to_record(self, compiled: bool = False):
        """The typed record the step functions read (``params.w_max_s``): one float per packed
        field (choices as their codes), then the action set as two arrays.

        Interpreted (the Pi, the emulator, ``--engine python``): a namedtuple
        (:data:`BehaviourRecord`), whose fields Python reads fastest. ``compiled``: the same
        fields as a numpy record of dtype :func:`record_dtype`, the actions padded to
        MAX_ACTIONS, which numba passes by reference and reads at fixed offsets (a namedtuple
        would be passed field by field to every call)."""
        import numpy as np

        values = [0.0] * len(PARAM_SLOTS)
        pack_fields(self, values, PARAM_SLOTS)
        values[PARAM_SLOTS["N_ACTIONS"]] = float(self.n_actions)
        actions = [self.action(i) for i in range(self.n_actions)]
        if not compiled:
            return BehaviourRecord(*values, np.array([a[0] for a in actions], dtype=np.float64),
                                   np.array([a[1] for a in actions], dtype=np.float64))
        record = np.zeros(1, dtype=record_dtype()).view(np.recarray)[0]
        for name, value in zip(RECORD_FIELDS, values):
            setattr(record, name, value)
        for i, (length_m, angle_rad) in enumerate(actions):
            record.action_length_m[i], record.action_angle_rad[i] = length_m, angle_rad
        return record


# --- the record, derived from the fields above -----------------------------------------------------
#: {slot name: position}: every packed field in declaration order, then the number of actions.
PARAM_SLOTS = slot_layout(BehaviourParams, extra=("N_ACTIONS",))
#: the record's number fields: each slot's name in lower case (``w_max_s``, ``eps_schedule``)
RECORD_FIELDS = tuple(name.lower() for name in PARAM_SLOTS)
#: the interpreted record: RECORD_FIELDS, then ``action_length_m`` and ``action_angle_rad``
BehaviourRecord = namedtuple("BehaviourRecord",
                             RECORD_FIELDS + ("action_length_m", "action_angle_rad"),
                             module=__name__)
#: room for the action set in the compiled record (a fixed size, so one compiled simulator serves all)
MAX_ACTIONS = 256
_RECORD_DTYPE = None


def record_dtype():
    """The numpy dtype of the record: RECORD_FIELDS as float64, then ``action_length_m`` (m)
    and ``action_angle_rad`` (rad, from the wall direction: pi/2 is straight along the
    marker's normal, into the arena), MAX_ACTIONS each."""
    global _RECORD_DTYPE
    if _RECORD_DTYPE is None:
        import numpy as np

        _RECORD_DTYPE = np.dtype([(name, np.float64) for name in RECORD_FIELDS]
                                 + [("action_length_m", np.float64, (MAX_ACTIONS,)),
                                    ("action_angle_rad", np.float64, (MAX_ACTIONS,))])
    return _RECORD_DTYPE
