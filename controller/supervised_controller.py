"""The control loop under supervision: what a RobotController shows in its status and how a
supervisor's ``set`` changes its behaviour parameters (validated as one change, kept across a
restart). The channel itself is kobot.controller.supervision's agent."""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Any


def changed_params(params, values: dict[str, Any]):
    """``params`` (a BehaviourParams) with ``values`` applied as one change, validated.

    KeyError for a name BehaviourParams does not have; ValueError for a value of the wrong
    type, out of range, or one that would reshape the Q-table (the action set or the landmark
    count cannot change under a running robot's learning).
    """
    names = set(params.field_names())
    clean: dict[str, Any] = {}
    for raw_name, value in values.items():
        name = str(raw_name).replace("-", "_")
        if name not in names:
            raise KeyError(name)
        current = getattr(params, name)
        if isinstance(current, bool) or current is None and isinstance(value, bool):
            ok = isinstance(value, bool)
        elif isinstance(current, (int, float)) or current is None:
            try:
                ok = isinstance(value, (int, float)) and not isinstance(value, bool) \
                    and math.isfinite(value)
            except OverflowError:   # an integer beyond any float
                ok = False
        elif isinstance(current, str):
            ok = isinstance(value, str)
        elif isinstance(current, (tuple, list)):
            ok = isinstance(value, list) and all(
                isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)
            value = tuple(float(v) for v in value) if ok else value
        else:
            ok = False
        if not ok:
            raise ValueError(f"{name} cannot be {value!r} (it is {type(current).__name__})")
        clean[name] = value
    new = params.replace(**clean)
    new.validate_for_robot()        # the Kobot-T's own limits (top speed, turn rate), too
    if (new.n_states, new.n_actions) != (params.n_states, params.n_actions):
        raise ValueError(", ".join(sorted(clean)) + " would change the Q-table's shape "
                         f"({params.n_states}x{params.n_actions}); restart the robot with it")
    return new


class ControllerSupervision:
    """What a RobotController shows and obeys through the agent (the `Supervised` protocol).

    The run loop hands it each cycle's record (``note``); the status is built from that, the
    controller's counters, the boards' identities read at start and an optional battery monitor.
    """

    def __init__(self, controller, *, profile: str = "robot", files: dict | None = None,
                 identities: dict | None = None, battery=None, base_params=None,
                 params_file: Path | None = None, overrides: dict | None = None):
        self.controller = controller
        self.profile = profile
        # `set` parameters are kept in params_file (kobot.controller.param_overrides) so that a
        # restart applies them again; base_params are the config's, what `set --reset` returns to
        self.base_params = base_params if base_params is not None else controller.params
        self.params_file = None if params_file is None else Path(params_file)
        self.overrides: dict[str, Any] = dict(overrides or {})
        self.files = {k: (None if v is None else Path(v)) for k, v in (files or {}).items()}
        self.identities = identities or {}
        self.battery = battery
        self.last = None
        self._battery_v = None
        self._battery_at = -math.inf

    def note(self, record) -> None:
        self.last = record

    def status_fields(self) -> dict:
        c = self.controller
        s = c.stats
        rec = self.last
        floor = float(rec.floor) if rec is not None and rec.ok else math.nan
        mode = "walking"
        if rec is not None and rec.ok:
            # the behaviour's modes: walk and turn (random walk, turning away), wait, goto (an
            # RL action or LBA's return, driven by odometry)
            mode = "waiting" if rec.waiting else ("acting" if rec.mode == "goto" else "walking")
        links = {"llc": c.llc.stats, "rnb": c.rnb.stats}
        body = {
            "algo": c.algo, "profile": self.profile, "mode": mode,
            "behaviour_state": rec.mode if rec is not None else "",
            "on_cue": bool(math.isfinite(floor) and floor > c.params.cue_threshold),
            "floor": None if not math.isfinite(floor) else round(floor, 1),
            "q_updates": s.q_updates, "shares": s.shares, "merged_entries": s.merged_entries,
            "cycles": s.cycles, "cycles_failed": s.failed_cycles, "saves": s.saves,
            "bus_errors": {name: st.crc_errors + st.io_errors + getattr(st, "timeouts", 0)
                           for name, st in links.items()},
            "firmware": {k: v.get("firmware") for k, v in self.identities.items()},
            "layout_hash": {k: v.get("layout_hash") for k, v in self.identities.items()},
            "pose": None if rec is None or not rec.ok else
            [round(rec.x_m, 3), round(rec.y_m, 3), round(rec.theta_rad, 3)],
            "params_set": self.overrides,
        }
        stamp = getattr(c, "stamp", None)
        if stamp is not None:
            body["run_id"] = stamp.run_id
            body["version"] = stamp.version
        battery_v = self._read_battery()
        if battery_v is not None:
            body["battery_v"] = round(battery_v, 3)
        return body

    def _read_battery(self):
        if self.battery is None:
            return None
        now = time.monotonic()
        if now - self._battery_at > 5.0:          # an I2C read every 5 s is plenty for a LiPo
            self._battery_at = now
            try:
                self._battery_v = float(self.battery.read().bus_voltage_v)
            except (OSError, ValueError, AttributeError):
                self._battery_v = None
        return self._battery_v

    def stop_motors(self) -> bool:
        return self.controller.stop_motors()

    def save(self) -> None:
        self.controller.save()

    def set_params(self, values: dict[str, Any]) -> None:
        c = self.controller
        new = changed_params(c.params, values)
        c.params = new
        c.params_record = new.to_record()
        for name in values:
            value = getattr(new, str(name).replace("-", "_"))
            self.overrides[str(name).replace("-", "_")] = \
                list(value) if isinstance(value, tuple) else value
        self._keep_overrides()
        # the cycle log records when the experiment's parameters changed
        c.log_event("set", params=values, cycle=c.stats.cycles)

    def reset_params(self) -> None:
        """`kobot swarm set --reset`: back to the config's parameters (the kept file goes)."""
        c = self.controller
        if (self.base_params.n_states, self.base_params.n_actions) != \
                (c.params.n_states, c.params.n_actions):  # pragma: no cover - set refuses those
            raise ValueError("the config's parameters have another Q-table shape")
        c.params = self.base_params
        c.params_record = self.base_params.to_record()
        self.overrides = {}
        self._keep_overrides()
        c.log_event("set_reset", cycle=c.stats.cycles)

    def _keep_overrides(self) -> None:
        from kobot.controller import param_overrides

        if self.params_file is None:
            return
        c = self.controller
        try:
            if self.overrides:
                stamp = c.stamp.fields()
                param_overrides.save_overrides(self.params_file, self.overrides,
                                               updated_utc=stamp["wall_utc"],
                                               run_id=stamp["run_id"])
            else:
                param_overrides.clear_overrides(self.params_file)
        except OSError as exc:  # the change holds in memory; a restart would lose it
            import logging

            logging.getLogger("kobot.supervision").warning(
                "cannot keep the parameters in %s (%s): a restart returns to the config's "
                "values", self.params_file, exc.strerror or exc)

    def file_path(self, name: str) -> Path | None:
        return self.files.get(name)
