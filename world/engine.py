"""The world engine: arena, cue, landmarks, robot kinematics, contacts and sensors.

One engine serves the register-level emulator (one robot stepped at 50 Hz) and the batch simulator
(thousands of robots at dt = 0.512 s). The state is structure-of-arrays over trials x robots; the
per-robot and per-trial functions are :func:`~kobot.controller.jit.jitable`, so they run as plain
Python when called from Python and are compiled inline into the simulator's numba loops. Nothing
here draws random numbers: noise comes from uniform arrays in [0, 1) that the caller draws from a
seeded generator, which keeps interpreted and compiled runs bit-identical.

The engine is split along its jobs; this module is the one to import (it re-exports the rest; the
engine's benchmark is :mod:`kobot.world.bench`):

- :mod:`~kobot.world.layout`   the state, noise and sensor arrays' fields (``W_*``,
  ``NZ_*``, ``S_*``);
- :mod:`~kobot.world.config`   the world's parameters (``WorldConfig``, ``P_*``);
- :mod:`~kobot.world.floor`    the cue and the floor sensors;
- :mod:`~kobot.world.motion`   tracks to poses, odometry (geometry from
  :mod:`kobot.controller.geometry`, shared with the controller);
- :mod:`~kobot.world.contacts` the contact solver;
- :mod:`~kobot.world.mechanics` the reference simulator's blocked moves and wall
  reflections (options, off by default);
- :mod:`~kobot.world.sensors`  RnB sectors and the camera;
- :mod:`~kobot.world.place`    allocation and placement;
- here: one step of a trial (``step_trial``), NAS, and the batch drivers (``step_world``,
  ``step_and_sense_world``, ``sense_world``, ``nas_world``) with their compiled twins
  (:func:`compiled`).

A step (``step_trial``) moves every robot, resolves contacts, updates odometry and refreshes
the sensor record for the new poses; the contact solver's last, contact-free pass over all
pairs doubles as the RnB robot-robot pass, so sensing costs no second pass.
"""

from __future__ import annotations

from kobot.controller.geometry import wrap_angle_rad
from kobot.controller.jit import jitable
from kobot.world.config import (
    P_BLOCKED_MOVE_DISTANCE_M,
    P_WALL_REFLECT_DISTANCE_M,
    WorldConfig,
)
from kobot.world.contacts import resolve_contacts, solve_contacts
from kobot.world.floor import floor_intensity, floor_sensor_intensities, on_cue
from kobot.world.layout import *
from kobot.world.layout import RNB_NONE, S_RNB_CLASS, W_X, W_Y
from kobot.world.mechanics import block_moves, reflect_at_walls
from kobot.world.motion import (
    move_trial,
    odometry_pose,
    odometry_trial,
    tracks_from_unicycle,
)
from kobot.world.place import (
    new_sense,
    new_world,
    place_robots,
    quiet_noise,
    set_poses,
)
from kobot.world.sensors import sector_of, sense_own, sense_trial

#: the world's angle wrap is the controller's (one geometry)
wrap_angle = wrap_angle_rad

__all__ = [
    "WorldConfig",
    "compiled",
    "floor_intensity",
    "floor_sensor_intensities",
    "jit_dependencies",
    "move_trial",
    "nas_trial",
    "nas_world",
    "new_sense",
    "new_world",
    "odometry_pose",
    "odometry_trial",
    "on_cue",
    "place_robots",
    "quiet_noise",
    "random_walk",
    "resolve_contacts",
    "sector_of",
    "sense_own",
    "sense_trial",
    "sense_world",
    "set_poses",
    "solve_contacts",
    "step_and_sense_world",
    "step_trial",
    "step_world",
    "tracks_from_unicycle",
    "wrap_angle",
]


@jitable
def step_trial(params, wt, v_left_m_s, v_right_m_s, dt_s, nt, st):
    """One world step of one trial (state wt, noise nt): move every robot with its track speeds
    (1-D arrays over robots), resolve contacts, update odometry, and refresh the sensor record
    st for the new poses (what sense_trial would give).
    Returns the contact solver's count of robots sent back."""
    move_trial(params, wt, v_left_m_s, v_right_m_s, dt_s, nt)
    if params[P_BLOCKED_MOVE_DISTANCE_M] > 0.0:
        block_moves(params, wt, st)
    if params[P_WALL_REFLECT_DISTANCE_M] > 0.0:
        reflect_at_walls(params, wt, nt, st)
    sent_back = solve_contacts(params, wt, st, True)
    odometry_trial(params, wt)
    sense_own(params, wt, nt, st)
    return sent_back


@jitable
def nas_trial(params, wt):
    """Fraction of one trial's robots inside the cue radius."""
    n = wt.shape[1]
    inside = 0
    for i in range(n):
        if on_cue(params, wt[W_X, i], wt[W_Y, i]):
            inside += 1
    return inside / n


# =================================================================================================
# batch drivers (interpreted as written; compiled() gives the numba versions)
# =================================================================================================
def step_world(params, world, v_left_m_s, v_right_m_s, dt_s, noise):
    """Step every trial: v_left_m_s / v_right_m_s are (n_trials, n_robots) track speeds.
    Returns how many robots the contact solver sent back. Sensors are not refreshed: use
    step_and_sense_world when the readings are wanted after every step (it is cheaper than
    step_world followed by sense_world)."""
    sent_back = 0
    for t in range(world.shape[0]):
        wt = world[t]
        move_trial(params, wt, v_left_m_s[t], v_right_m_s[t], dt_s, noise[t])
        sent_back += resolve_contacts(params, wt)
        odometry_trial(params, wt)
    return sent_back


def step_and_sense_world(params, world, v_left_m_s, v_right_m_s, dt_s, noise, sense):
    """step_world, then every robot's readings in sense for the new poses."""
    sent_back = 0
    for t in range(world.shape[0]):
        sent_back += step_trial(params, world[t], v_left_m_s[t], v_right_m_s[t], dt_s, noise[t],
                                sense[t])
    return sent_back


def sense_world(params, world, noise, sense):
    for t in range(world.shape[0]):
        sense_trial(params, world[t], noise[t], sense[t])


def nas_world(params, world, out):
    for t in range(world.shape[0]):
        out[t] = nas_trial(params, world[t])


def random_walk(params, world, sense, noise, rand, dt_s, v_m_s, omega_rad_s, v_left, v_right):
    """A stripped-down swarm for benchmarking the world: per step every robot turns on the spot
    while something is in its front sectors, otherwise drives forward with a random turn rate;
    then the world steps (and senses). sense must be current on entry (sense_world). noise is
    (T, N, NZ_SIZE) (reused every step: quiet noise for a noise-free world), rand (steps, T, N).
    """
    n_steps = rand.shape[0]
    n_trials = world.shape[0]
    n = world.shape[2]
    sent_back = 0
    for s in range(n_steps):
        for t in range(n_trials):
            st = sense[t]
            for i in range(n):
                blocked = (st[i, S_RNB_CLASS] != RNB_NONE
                           or st[i, S_RNB_CLASS + 1] != RNB_NONE
                           or st[i, S_RNB_CLASS + 7] != RNB_NONE)
                if blocked:
                    vl, vr = tracks_from_unicycle(params, 0.0, omega_rad_s)
                else:
                    w = omega_rad_s * (2.0 * rand[s, t, i] - 1.0)
                    vl, vr = tracks_from_unicycle(params, v_m_s, w)
                v_left[t, i] = vl
                v_right[t, i] = vr
            sent_back += step_trial(params, world[t], v_left[t], v_right[t], dt_s, noise[t], st)
    return sent_back


def jit_dependencies() -> list:
    """The modules a compiled loop over the world inlines: a change in any of them recompiles."""
    from kobot.controller import geometry, jit, packing
    from kobot.controller.behaviours import layout as observation_layout
    from kobot.world import config, contacts, floor, layout, mechanics, motion, sensors

    return [geometry, jit, packing, observation_layout, config, layout, floor, motion, sensors,
            contacts, mechanics]


class _Compiled:
    """numba-compiled twins of the batch drivers, built on first use (cached on disk, and
    recompiled when any module of the engine, the geometry or the jit helpers change)."""

    def __init__(self) -> None:
        from kobot.world.jit import compile_with_dependencies

        def build(func):
            # The drivers allocate nothing, so they run without numba's reference counting:
            # its atomic updates around every call that passes an array view would cost more
            # than the physics of a robot step.
            return compile_with_dependencies(func, jit_dependencies(), _nrt=False)

        self.step_world = build(step_world)
        self.step_and_sense_world = build(step_and_sense_world)
        self.sense_world = build(sense_world)
        self.nas_world = build(nas_world)
        self.random_walk = build(random_walk)


_COMPILED: _Compiled | None = None


def compiled() -> _Compiled:
    global _COMPILED
    if _COMPILED is None:
        _COMPILED = _Compiled()
    return _COMPILED

