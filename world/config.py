"""The world's parameters: a documented dataclass (SI units) and its packing into a float64 array.

Compiled code cannot take a dataclass, so :meth:`WorldConfig.pack` lays every number out in one
flat ``float64`` array at the ``P_*`` indices below; the kernels in :mod:`kobot.world.engine`
read only that array. Landmarks are appended after the fixed block, four numbers each.

Geometry conventions (used everywhere in the world engine):

- The arena spans ``0 <= x <= arena_width_m`` and ``0 <= y <= arena_height_m``; walls are its
  edges. Angles are radians, counter-clockwise from +x; a robot's heading ``theta`` points forward.
- The "long walls" are the two walls parallel to the arena's longer side. By default three
  landmarks sit on each, at 1/4, 1/2 and 3/4 of its length. Landmark index order: the first long
  wall (x = 0, or y = 0 for a wide arena) in increasing coordinate, then the opposite wall in
  increasing coordinate. ArUco IDs default to the index.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from kobot.controller.packing import pack_fields, packed, prefixed, slot_layout, unpacked
from kobot.world.scenes import THESIS_ARENA_M, THESIS_CUE_RADIUS_M

# per landmark, at P_LM_BASE + LM_STRIDE * k + LM_*
LM_X_M = 0
LM_Y_M = 1
LM_NORMAL_RAD = 2
LM_ARUCO_ID = 3
LM_STRIDE = 4

# The default width (standard deviation) of the cue's Gaussian gradient, as a fraction of its
# radius. The thesis gives each cue one size ("cue r = 0.7 m") and a Gaussian has one width, so
# the reference simulator plausibly uses that size as sigma and cuts the disc there; the
# intensity then falls from 255 at the centre to 255 exp(-1/2) ~ 155 at the edge. The choice
# and its measured effect (r/3, r/2, 0.55 r, 0.7 r, r) are in controller/behaviours/README.md.
CUE_SIGMA_PER_RADIUS = 1.0


@dataclass(frozen=True)
class Landmark:
    """One ArUco marker on a wall: centre position, inward normal and marker ID."""

    x_m: float
    y_m: float
    normal_rad: float
    aruco_id: int


@dataclass(frozen=True)
class WorldConfig:
    """Everything the world engine needs to know, in SI units.

    Defaults are the thesis' kinematic simulation (section 3 of the brief) in its smallest
    arena: 2.5 x 5 m, cue of radius 0.7 m at the centre, robots of radius 0.06 m, RnB sensing
    range 0.06 m, landmarks seen within 0.3 m in any direction, and no noise.
    """

    arena_width_m: float = packed(THESIS_ARENA_M[0], slot="ARENA_W_M")
    arena_height_m: float = packed(THESIS_ARENA_M[1], slot="ARENA_H_M")
    #: cue centre; None puts it at the arena centre (as in the thesis)
    cue_x_m: float | None = packed(None, encode=lambda c: c.cue_centre_m[0])
    cue_y_m: float | None = packed(None, encode=lambda c: c.cue_centre_m[1])
    #: inside this radius the floor is grey (intensity > 0) and a robot counts as aggregated (NAS)
    cue_radius_m: float = THESIS_CUE_RADIUS_M
    #: standard deviation of the Gaussian grey gradient; None means CUE_SIGMA_PER_RADIUS (1)
    #: times cue_radius_m, so the intensity falls from 255 at the centre to ~155 at the edge,
    #: then drops to 0
    cue_sigma_m: float | None = packed(None, encode=lambda c: c.cue_sigma)
    cue_peak_intensity: float = packed(255.0, slot="CUE_PEAK")
    robot_radius_m: float = 0.06
    #: distance between the two tracks' centre lines (thesis: d = 99 mm); the world uses the usual
    #: differential-drive form omega = (v_right - v_left) / track_distance_m
    track_distance_m: float = 0.099
    #: each track's ground speed is clipped to +-this; inf leaves commands unclipped, which is what
    #: the thesis' kinematic simulation does (the emulator's motor model saturates on its own)
    track_speed_limit_m_s: float = math.inf
    #: track slip: each track's ground speed is its commanded speed times (1 + slip*(2u-1)),
    #: u uniform in [0, 1) -- a symmetric relative error, 0 for none
    track_slip: float = 0.0
    #: odometry: the distance increment is scaled by (1 + noise*(2u-1)) ...
    odometry_distance_noise: float = packed(0.0, slot="ODO_DIST_NOISE")
    #: ... and the heading increment gets +- this many radians per metre travelled (uniform)
    odometry_heading_noise_rad_per_m: float = packed(0.0, slot="ODO_HEADING_NOISE_RAD_PER_M")
    #: True: odometry integrates the robot's true motion (what a simulator knows); False: it
    #: integrates the commanded track motion like encoders do, so pushes and blocked tracks are
    #: not seen by it
    odometry_ideal: bool = packed(False, slot="ODO_IDEAL")
    #: RnB: an object is reported in a sector when its surface is within this distance of the
    #: robot's rim (thesis simulation: 0.06 m)
    rnb_max_range_m: float = 0.06
    #: uniform noise +- this on each reported range
    rnb_range_noise_m: float = 0.0
    #: camera horizontal field of view, centred on the heading. The thesis' simulation detects a
    #: landmark by distance alone ("sees them within 0.3 m"), so the default is all round (2 pi);
    #: the Raspberry Pi camera v2 of a real robot sees 62.2 deg (math.radians(62.2))
    camera_fov_rad: float = packed(2.0 * math.pi, slot="CAM_FOV_RAD")
    #: landmarks farther than this from the robot's centre are not detected (reference simulator
    #: 0.3 m; the lab's real robots 0.5 m)
    camera_range_m: float = packed(0.3, slot="CAM_RANGE_M")
    #: a marker seen more obliquely than this (angle between its normal and the line to the robot)
    #: is not detected; pi/2 means any marker in front of the robot's camera counts
    camera_max_incidence_rad: float = packed(math.pi / 2, slot="CAM_MAX_INCIDENCE_RAD")
    camera_distance_noise_m: float = packed(0.0, slot="CAM_DIST_NOISE_M")
    camera_bearing_noise_rad: float = packed(0.0, slot="CAM_BEARING_NOISE_RAD")
    #: the four floor IR sensors sit at (+-forward, +-lateral) in the robot frame: front-left,
    #: front-right, rear-left, rear-right
    floor_sensor_forward_m: float = 0.03
    floor_sensor_lateral_m: float = 0.03
    #: relaxation passes of the contact solver before it falls back to undoing offending moves
    contact_passes: int = 24
    #: the cue's Gaussian width as a fraction of the arena's shorter side; when set it takes the
    #: place of cue_sigma_m (the reference simulator: 1/11 of the short side, whatever the cue)
    cue_sigma_short_side_fraction: float | None = unpacked(None)
    #: True: the floor intensity is rounded to a whole grey level 0..255, as in the reference
    #: simulator's cue image (uint8), so the grey ends where 255 g < 0.5 even inside the radius
    cue_quantized: bool = False
    #: True: a robot counts as on the cue (NAS, S_ON_CUE) when the floor under it reads > 0,
    #: the reference simulator's NAS; False: when its centre is inside cue_radius_m
    nas_by_intensity: bool = False
    #: the floor reads 0 within this distance of a wall (the reference simulator: its landmark
    #: visibility radius + 2 px = 78 px = 0.3047 m, which hides the marker discs and the border
    #: drawn into its floor image); 0: no margin
    floor_wall_margin_m: float = 0.0
    #: --- the reference simulator's mechanics (github arash-sadeghi/RLA, MAIN_SIMULATOR_FILES/
    #: HEADER.py at b61e1d7 = H), each off by default (docs/design/fidelity.md R02, R05, R06, R09,
    #: R12). True: a step turns the robot first and then moves it along its new heading, so a
    #: command of omega = e / dt turns it outright (H:621-625, turns are instant)
    instant_turns: bool = False
    #: > 0: a move that would bring a robot's centre this close to another's is not made (robots
    #: in index order, each against the others' positions as they stand: H:633-645, 42 px =
    #: 0.1640625 m); the robot learns it through its sensor record (S_BLOCKED); 0: off
    blocked_move_distance_m: float = 0.0
    #: > 0: a robot whose centre is this close to a wall while heading at it (or along it) is
    #: given a uniformly random heading in the half-plane away from that wall (H:320-338, 30 px =
    #: 0.1171875 m) and learns it through its sensor record (S_WALL_HIT); 0: off
    wall_reflect_distance_m: float = 0.0
    #: True (with wall_reflect_distance_m): a robot whose heading was last set by an aim (the
    #: behaviour's CMD_AIMED, an LBA return) at an angle the simulator leaves outside [0, 360] deg
    #: is never turned away from a wall: it slides along it until a meeting turns it. The
    #: simulator's LBA sets the heading to atan2 in (-180, 180] deg without wrapping it (03d9b2e
    #: H:668-672, b61e1d7 H:517-521; RL wraps its own, H:864 at 03d9b2e), and its wall test only
    #: matches headings in [0, 360] (03d9b2e H:463-466, b61e1d7 H:326-329): negative is a heading
    #: with a component towards x = 0 (the simulator's sin(rotation) < 0)
    unwrapped_aim_headings: bool = False
    #: > 0: initial positions drawn without replacement from a grid of this spacing (H:165-177,
    #: 84 px = 0.328125 m), headings from start_grid_headings values evenly spaced over [0, 360]
    #: deg inclusive; 0: uniform random contact-free poses
    #: how close a robot's centre may come to a wall; None: its radius (the body touches the wall).
    #: The reference simulator clamps centres to [1, L - 1] px (03d9b2e H:781-784, b61e1d7
    #: H:626-629: 1 px = 0.00390625 m), so a robot it does not turn away from a wall (an LBA
    #: return at an unwrapped heading) presses its centre almost onto the wall
    wall_clearance_m: float | None = packed(None, encode=lambda c: c.wall_clearance)
    #: False: walls are not reported in the RnB sectors (so they never hide a robot there). The
    #: reference simulator's robots sense no walls: walls act only through its reflection rule, and
    #: two robots meet by centre distance alone, whatever is between them (03d9b2e H:498-510,
    #: b61e1d7 H:360-373); its profiles use no wall reading (no virtual force, no RnB hit rule)
    rnb_senses_walls: bool = True
    start_grid_spacing_m: float = unpacked(0.0)
    start_grid_headings: int = unpacked(10)
    #: the cue's centre at the middle of the short side and this fraction of the long side
    #: (H:149, 3/4); None: cue_x_m / cue_y_m, or the arena centre
    cue_centre_long_fraction: float | None = unpacked(None)
    #: positions of the landmarks along each long wall, as fractions of its length
    landmark_fractions: tuple[float, ...] = unpacked((0.25, 0.5, 0.75))
    #: explicit landmarks; when given they replace the ones built from landmark_fractions
    landmarks: tuple[Landmark, ...] | None = unpacked(None)
    #: ArUco IDs of the generated landmarks (default 0..n-1)
    landmark_ids: tuple[int, ...] | None = unpacked(None)

    def __post_init__(self) -> None:
        problems = []
        for name in ("arena_width_m", "arena_height_m", "robot_radius_m", "track_distance_m",
                     "cue_peak_intensity", "track_speed_limit_m_s", "camera_fov_rad"):
            if not getattr(self, name) > 0:
                problems.append(f"{name} must be > 0 (got {getattr(self, name)!r})")
        for name in ("cue_radius_m", "track_slip", "odometry_distance_noise",
                     "odometry_heading_noise_rad_per_m", "rnb_max_range_m", "rnb_range_noise_m",
                     "camera_range_m", "camera_distance_noise_m", "camera_bearing_noise_rad"):
            if not getattr(self, name) >= 0:
                problems.append(f"{name} must be >= 0 (got {getattr(self, name)!r})")
        if (self.cue_sigma_short_side_fraction is not None
                and not self.cue_sigma_short_side_fraction > 0):
            problems.append("cue_sigma_short_side_fraction must be > 0 or None "
                            f"(got {self.cue_sigma_short_side_fraction!r})")
        if not self.floor_wall_margin_m >= 0:
            problems.append(f"floor_wall_margin_m must be >= 0 (got {self.floor_wall_margin_m!r})")
        if self.cue_sigma_m is not None and not self.cue_sigma_m > 0:
            problems.append(f"cue_sigma_m must be > 0 or None (got {self.cue_sigma_m!r})")
        if 2 * self.robot_radius_m >= min(self.arena_width_m, self.arena_height_m):
            problems.append("the arena must be wider than one robot (2 * robot_radius_m)")
        for name in ("blocked_move_distance_m", "wall_reflect_distance_m", "start_grid_spacing_m"):
            if not getattr(self, name) >= 0:
                problems.append(f"{name} must be >= 0 (0: off), got {getattr(self, name)!r}")
        if int(self.start_grid_headings) != self.start_grid_headings or self.start_grid_headings < 1:
            problems.append(f"start_grid_headings must be a positive integer (got {self.start_grid_headings!r})")
        if self.wall_clearance_m is not None and not 0 <= self.wall_clearance_m < 0.5 * min(
                self.arena_width_m, self.arena_height_m):
            problems.append("wall_clearance_m must lie in [0, half the arena's short side) or be None "
                            f"(got {self.wall_clearance_m!r})")
        if self.cue_centre_long_fraction is not None and not 0 <= self.cue_centre_long_fraction <= 1:
            problems.append("cue_centre_long_fraction must lie in [0, 1] or be None "
                            f"(got {self.cue_centre_long_fraction!r})")
        if self.contact_passes < 1:
            problems.append("contact_passes must be >= 1")
        for f in self.landmark_fractions:
            if not 0.0 <= f <= 1.0:
                problems.append(f"landmark_fractions must lie in [0, 1] (got {f!r})")
        if self.landmark_ids is not None and len(self.landmark_ids) != 2 * len(self.landmark_fractions):
            problems.append("landmark_ids needs one ID per generated landmark "
                            f"({2 * len(self.landmark_fractions)})")
        if problems:
            raise ValueError("invalid WorldConfig: " + "; ".join(problems))

    # ---- derived values -------------------------------------------------------------------------
    @property
    def cue_centre_m(self) -> tuple[float, float]:
        f = self.cue_centre_long_fraction
        if f is not None:
            if self.arena_height_m >= self.arena_width_m:
                return self.arena_width_m / 2, f * self.arena_height_m
            return f * self.arena_width_m, self.arena_height_m / 2
        cx = self.arena_width_m / 2 if self.cue_x_m is None else self.cue_x_m
        cy = self.arena_height_m / 2 if self.cue_y_m is None else self.cue_y_m
        return cx, cy

    @property
    def wall_clearance(self) -> float:
        return self.robot_radius_m if self.wall_clearance_m is None else self.wall_clearance_m

    @property
    def cue_sigma(self) -> float:
        if self.cue_sigma_short_side_fraction is not None:
            return self.cue_sigma_short_side_fraction * min(self.arena_width_m, self.arena_height_m)
        if self.cue_sigma_m is not None:
            return self.cue_sigma_m
        # a zero-radius cue has no gradient; keep sigma positive so the formula stays finite
        return CUE_SIGMA_PER_RADIUS * self.cue_radius_m if self.cue_radius_m > 0 else 1.0

    def landmark_list(self) -> tuple[Landmark, ...]:
        if self.landmarks is not None:
            return tuple(self.landmarks)
        w, h = self.arena_width_m, self.arena_height_m
        n = len(self.landmark_fractions)
        ids = self.landmark_ids if self.landmark_ids is not None else tuple(range(2 * n))
        out = []
        if h >= w:  # long walls are x = 0 (normal +x) and x = w (normal -x)
            for k, f in enumerate(self.landmark_fractions):
                out.append(Landmark(0.0, f * h, 0.0, ids[k]))
            for k, f in enumerate(self.landmark_fractions):
                out.append(Landmark(w, f * h, math.pi, ids[n + k]))
        else:  # long walls are y = 0 (normal +y) and y = h (normal -y)
            for k, f in enumerate(self.landmark_fractions):
                out.append(Landmark(f * w, 0.0, math.pi / 2, ids[k]))
            for k, f in enumerate(self.landmark_fractions):
                out.append(Landmark(f * w, h, -math.pi / 2, ids[n + k]))
        return tuple(out)

    @property
    def n_landmarks(self) -> int:
        return len(self.landmark_list())

    @property
    def has_noise(self) -> bool:
        """True when any noise term is on (a caller can skip drawing noise uniforms otherwise)."""
        return any(getattr(self, name) > 0 for name in (
            "track_slip", "odometry_distance_noise", "odometry_heading_noise_rad_per_m",
            "rnb_range_noise_m", "camera_distance_noise_m", "camera_bearing_noise_rad"))

    @property
    def noise_width(self) -> int:
        """Uniforms per robot and step the world takes: the noise terms, plus one for the random
        wall reflection when that is on (NZ_REFLECT)."""
        from kobot.world.layout import NZ_SIZE

        return NZ_SIZE + (1 if self.wall_reflect_distance_m > 0 else 0)

    @property
    def noise_columns_read(self) -> tuple:
        """The columns of a step's noise uniforms (``NZ_*``, sorted) the world reads: those of the
        terms that are on, and the wall reflection's. The others are drawn (the stream's layout
        is noise_width uniforms per robot and step) but never read, so a caller may skip them."""
        from kobot.world import layout as L

        terms = ((self.track_slip, (L.NZ_SLIP_LEFT, L.NZ_SLIP_RIGHT)),
                 (self.odometry_distance_noise, (L.NZ_ODO_DIST,)),
                 (self.odometry_heading_noise_rad_per_m, (L.NZ_ODO_HEADING,)),
                 (self.rnb_range_noise_m, tuple(L.NZ_RNB_RANGE + k for k in range(L.N_SECTORS))),
                 (self.camera_distance_noise_m, (L.NZ_CAM_DIST,)),
                 (self.camera_bearing_noise_rad, (L.NZ_CAM_BEARING, L.NZ_CAM_NORMAL)),
                 (self.wall_reflect_distance_m, (L.NZ_REFLECT,)))
        return tuple(sorted(c for value, cols in terms if value > 0 for c in cols))

    @property
    def needs_uniforms(self) -> bool:
        """True when a step needs fresh uniforms: noise, or the random wall reflection."""
        return self.has_noise or self.wall_reflect_distance_m > 0

    def pack(self) -> np.ndarray:
        """The float64 params array the compiled kernels read (indices P_*)."""
        lms = self.landmark_list()
        p = np.zeros(P_LM_BASE + LM_STRIDE * len(lms), dtype=np.float64)
        pack_fields(self, p, WORLD_SLOTS)
        p[WORLD_SLOTS["N_LANDMARKS"]] = float(len(lms))
        for k, lm in enumerate(lms):
            base = P_LM_BASE + LM_STRIDE * k
            p[base + LM_X_M] = lm.x_m
            p[base + LM_Y_M] = lm.y_m
            p[base + LM_NORMAL_RAD] = lm.normal_rad
            p[base + LM_ARUCO_ID] = float(lm.aruco_id)
        return p

    def as_dict(self) -> dict:
        """Plain values for a scenario record (JSON-friendly)."""
        out = {}
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name == "landmarks" and v is not None:
                v = [vars(lm) for lm in v]
            elif isinstance(v, tuple):
                v = list(v)
            out[f.name] = v
        return out


# ---- indices into the packed params array, derived from the fields above ------------------------
# Every packed field in declaration order (a new number field `foo_m` is P_FOO_M with no other
# edit; see kobot.controller.packing), then the landmark count and the landmarks.
WORLD_SLOTS = slot_layout(WorldConfig, extra=("N_LANDMARKS",))
WORLD_INDICES = prefixed(WORLD_SLOTS, "P_")
globals().update(WORLD_INDICES)
P_LM_BASE = len(WORLD_SLOTS)
