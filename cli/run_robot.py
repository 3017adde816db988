"""`kobot run` on a robot: the control loop against the real boards, with its camera, Q-table
link, supervision, log and learning state."""

from __future__ import annotations

import json
import threading
from pathlib import Path

from kobot.cli import argtypes
from kobot.cli.argtypes import HardwareError, UsageError
from kobot.cli.floor_calibration import restore_floor_calibration
from kobot.cli.run_common import (
    EXIT_BOARD_FAILURE,
    RNB_MAX_ROBOT_ID,
    error,
    install_stop_signals,
    lock_robot,
    log,
    open_board_transport,
    restore_signals,
    robot_behaviour_params,
)
from kobot.controller.behaviours.algorithms import algorithm
from kobot.controller.runlog import kobot_version
from kobot.protocol.generated.robot import LANDMARK_DETECTION_RANGE_M, LANDMARK_MARKER_LENGTH_M


def _robot_setup(args):
    """(cfg, robot_id, params, base_params, overrides) of `kobot run` on a robot: the config,
    the robot's ID checked against it and the RnB's one byte, the behaviour parameters with
    the `kobot swarm set` values restored; UsageError naming what is wrong."""
    from kobot.controller.config import ConfigError, load_config
    from kobot.controller.odometry import OdometryCalibration

    try:
        cfg = load_config(args.config)
    except ConfigError as exc:
        raise UsageError(str(exc)) from None
    robot_id = cfg.robot_id if args.robot_id is None else args.robot_id
    if not 0 <= cfg.robot_id <= RNB_MAX_ROBOT_ID:
        raise UsageError(f"robot_id = {cfg.robot_id} in {args.config}: the RnB board sends IDs "
                         f"0..{RNB_MAX_ROBOT_ID} in one byte (255 means none); choose one of "
                         "those")
    if robot_id != cfg.robot_id:
        raise UsageError(f"--robot-id {robot_id} disagrees with robot_id = {cfg.robot_id} in "
                         f"{args.config}; fix one of them (the ID must be the one the robot's "
                         f"RnB board sends)")
    try:
        cal = (OdometryCalibration.load(cfg.odometry_calibration_path)
               if cfg.odometry_calibration_path else OdometryCalibration())
        params = robot_behaviour_params(args, len(args.landmark_ids) if args.landmark_ids else 6)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    base_params = params
    params, overrides = _restore_set_params(cfg, params)
    return cfg, robot_id, cal, params, base_params, overrides


def _state_store(args, cfg, spec, shape, params):
    """The robot's learning-state store (None when the algorithm keeps none or files.state is
    not set), its file checked before the robot moves; UsageError when it cannot be used."""
    from kobot.controller.persistence import StateStore, StateUnusableError
    from kobot.controller.robot import learning_layout

    if args.log:
        argtypes.check_writable_file(args.log, "--log")
    if spec.keeps_state and cfg.state_path is not None:
        # checked now, before the robot moves: a state file that cannot be written would
        # otherwise only show at the first save, after the learning it was meant to keep
        argtypes.check_writable_file(cfg.state_path, f"files.state in {args.config}")
    if not spec.keeps_state:
        return None
    if cfg.state_path is None:
        log.warning("files.state is not set in %s: what this robot learns is lost at exit",
                    args.config)
        return None
    store = StateStore(cfg.state_path, shape, layout=learning_layout(args.algo, params),
                       save_every_updates=cfg.save_every_updates, key=cfg.swarm_key)
    try:
        aside = store.check_file()
    except StateUnusableError as exc:
        raise UsageError(str(exc)) from None
    if aside is not None:   # before anything moves: the user hears it, not a log line
        raise UsageError(f"the learning state {cfg.state_path} is unusable "
                         f"({store.corrupt_reason}); moved it to {aside}. Run again to "
                         "start with an empty Q-table, or put a good state file back")
    return store


def run_robot(args) -> int:
    from kobot.controller.behaviours.dispatch import algo_code, uses_q_table
    from kobot.controller.irshare import SHARE_WINDOW_S, ir_link
    from kobot.controller.odometry import Odometry
    from kobot.controller.robot import NoCamera, RobotController
    from kobot.protocol.client import LlcClient, RnbClient

    try:
        cfg, robot_id, cal, params, base_params, overrides = _robot_setup(args)
        shape = params.new_q_table().shape if uses_q_table(algo_code(args.algo)) else (1, 1)
        spec = algorithm(args.algo)
        store = _state_store(args, cfg, spec, shape, params)
        robot_lock = lock_robot(args, robot_id)
    except UsageError as exc:
        return error(str(exc))
    camera = NoCamera()
    link = None
    log_file = None
    transport = None
    opened = []   # what _start_and_run opened (the supervision agent), closed below
    stop = threading.Event()
    previous = install_stop_signals(stop)
    try:
        if spec.needs_landmarks:
            camera = _open_camera(args, cfg, params)
        sharing = args.sharing or cfg.sharing
        if spec.shares and sharing == "wifi":
            link = _open_link(cfg, shape)
        if args.log:
            log_file = open(args.log, "a", encoding="utf-8")  # noqa: SIM115 - closed below
        try:
            transport = open_board_transport(args)
        except OSError as exc:  # pyserial's SerialException too (an OSError without errno)
            where = args.serial or f"/dev/i2c-{args.bus}"
            return error(f"cannot open the link to the boards ({where}): {exc}. Check the "
                         "device / URL (--serial, --bus) and its permissions",
                         EXIT_BOARD_FAILURE)
        llc, rnb = LlcClient(transport), RnbClient(transport)
        if spec.shares and sharing == "ir":
            link = ir_link(rnb, robot_id, cfg.swarm_key, shape)
        controller = RobotController(
            llc, rnb, algo=args.algo, robot_id=robot_id, params=params, seed=args.seed,
            share_window_s=SHARE_WINDOW_S[sharing],
            camera=camera, landmark_ids=args.landmark_ids, odometry=Odometry(cal), link=link,
            store=store, log_file=log_file, period_s=args.period_s,
            max_failed_cycles=args.max_failed_cycles, link_grace_s=args.link_grace_s)
        return _start_and_run(args, cfg, controller, llc, rnb, link, stop, base_params,
                              overrides, opened)
    except HardwareError as exc:
        return error(str(exc), EXIT_BOARD_FAILURE)
    except (ValueError, RuntimeError) as exc:
        return error(str(exc))
    finally:
        restore_signals(previous)
        for thing in (camera, link, log_file, transport, *opened, robot_lock):
            close = getattr(thing, "close", None)
            if close is not None:
                close()


def _start_and_run(args, cfg, controller, llc, rnb, link, stop, base_params, overrides,
                   opened: list) -> int:
    """The exit status: start the controller on the boards, run it until stopped (telling
    systemd it is up and alive), shut it down and report. The supervision agent it opens is
    appended to ``opened`` for the caller to close."""
    from kobot.controller.persistence import StateMismatchError, StateUnusableError
    from kobot.controller.robot import PersistentBoardFailure
    from kobot.controller.sdnotify import Notifier
    from kobot.protocol.client import BoardError

    robot_id = controller.robot_id
    try:
        controller.start()
        _check_rnb_id(rnb, robot_id, args.algo)
        restore_floor_calibration(llc, cfg.floor_calibration_path)
        controller.remember_board_setup()  # what a reset board gets back
    except (BoardError, OSError) as exc:
        return error(f"cannot start: {exc}", EXIT_BOARD_FAILURE)
    except (StateMismatchError, StateUnusableError) as exc:
        return error(str(exc))
    if overrides:
        controller.log_event("params_restored", params=overrides)
    failure = None
    try:
        supervisor = _open_supervision(args, cfg, controller, llc, rnb,
                                       base_params=base_params, overrides=overrides)
    except OSError as exc:
        return error(f"supervision: {exc.strerror or exc}")
    opened.append(supervisor)
    log.info("robot %d running %s at %.3g Hz%s", robot_id, args.algo, 1.0 / args.period_s,
             "; waiting for `kobot swarm start`" if args.wait_for_start else "")
    # systemd (Type=notify, WatchdogSec): up now, and alive as long as the loop cycles
    notifier = Notifier()
    notifier.ready(f"robot {robot_id} running {args.algo}")
    try:
        controller.run(stop, duration_s=args.duration, supervisor=supervisor,
                       watchdog=notifier.watchdog)
    except PersistentBoardFailure as exc:
        failure = exc
    notifier.stopping()
    notifier.close()
    saved = controller.shutdown()
    _report(controller, link, args)
    if failure is not None:
        return error(str(failure), EXIT_BOARD_FAILURE)
    if not saved:
        return error(f"the learning state could not be saved to {cfg.state_path}; free "
                     "space there or set files.state to a writable place",
                     EXIT_BOARD_FAILURE)
    return 0


class _TransportBus:
    """smbus2's two block calls the INA219 driver uses, over any of our transports (a serial
    bridge to the robot's I2C bus carries the INA219 as it carries the boards)."""

    def __init__(self, transport):
        self.transport = transport

    def read_i2c_block_data(self, address: int, register: int, length: int) -> list[int]:
        return list(self.transport.write_read(address, bytes([register]), length))

    def write_i2c_block_data(self, address: int, register: int, data) -> None:
        self.transport.write(address, bytes([register, *data]))


def _battery_monitor(transport):
    """The INA219 on the robot's I2C bus, for the status' battery voltage: on the SMBus itself,
    or through the transport (a serial bridge, an emulator's TCP port); None when the chip does
    not answer (the status then has no battery_v and the views show '-')."""
    from kobot.controller.peripherals import INA219

    bus = getattr(transport, "bus", None)
    if bus is None:
        bus = _TransportBus(transport)
    try:
        monitor = INA219(bus)
        monitor.configure()
        return monitor
    except (OSError, ValueError, TimeoutError, RuntimeError) as exc:
        log.warning("battery monitor: %s; the status goes without battery voltage", exc)
        return None


def _restore_set_params(cfg, params):
    """(params, overrides): the config's ``params`` with what `kobot swarm set` changed before
    a restart applied again (kobot.controller.param_overrides), said in one line; a file that
    cannot be used is named in one warning and the config's values apply."""
    from kobot.controller import param_overrides
    from kobot.controller.supervised_controller import changed_params

    path = param_overrides.overrides_path(cfg.state_path)
    try:
        overrides = param_overrides.load_overrides(path)
        if not overrides:
            return params, {}
        restored = changed_params(params, overrides)
    except (ValueError, KeyError) as exc:
        log.warning("parameters kept from `kobot swarm set` not applied (%s); the config's "
                    "values apply (`kobot swarm set --reset` removes %s)",
                    exc if isinstance(exc, ValueError) else f"{path}: no parameter {exc}", path)
        return params, {}
    log.info("parameters set by `kobot swarm set` applied again from %s: %s", path,
             ", ".join(f"{k}={v}" for k, v in sorted(overrides.items())))
    return restored, overrides


def _open_supervision(args, cfg, controller, llc, rnb, *, base_params=None, overrides=None):
    """The robot's end of `kobot swarm` (docs/swarm.md): statuses out, signed commands in."""
    from kobot.controller import param_overrides
    from kobot.controller.supervised_controller import ControllerSupervision
    from kobot.controller.supervision import SupervisionAgent

    identities = {}
    for name, client in (("llc", llc), ("rnb", rnb)):
        try:
            ident = client.identify(check=False)
            identities[name] = {"firmware": ident.fw_version,
                                "layout_hash": f"0x{ident.layout_hash:08X}"}
        except Exception:  # noqa: BLE001 - the status reports what it could read
            identities[name] = {"firmware": None, "layout_hash": None}
    files = {"log": args.log, "state": cfg.state_path, "config": args.config}
    robot = ControllerSupervision(controller, files=files, identities=identities,
                                  battery=_battery_monitor(llc.transport),
                                  base_params=base_params,
                                  params_file=param_overrides.overrides_path(cfg.state_path),
                                  overrides=overrides)
    port = cfg.supervision_port if args.supervision_bind_port is None else args.supervision_bind_port
    return SupervisionAgent(
        controller.robot_id, cfg.swarm_key, robot, port=port,
        status_destinations=[(cfg.broadcast_address, cfg.supervision_port)],
        start_running=not args.wait_for_start,
        on_event=lambda message: log.info("supervisor: %s", message))


def _open_link(cfg, shape):
    """The robot's Q-table link, its sequence numbers from the boot counter kept beside the
    learning state (so a robot whose clock went back is not stale to the others)."""
    from kobot.controller.comms import QTableLink
    from kobot.controller.qtable_wire import initial_sequence, next_boot_epoch

    first = None
    if cfg.state_path is not None:
        boot_file = Path(cfg.state_path).with_name(Path(cfg.state_path).name + ".boot")
        try:
            first = initial_sequence(next_boot_epoch(boot_file))
        except OSError as exc:
            log.warning("cannot keep the boot counter in %s (%s): Q-table sequence numbers "
                        "follow the clock", boot_file, exc.strerror or exc)
    else:
        log.warning("files.state is not set: Q-table sequence numbers follow the clock (a "
                    "robot whose clock goes back is ignored by the others for up to 30 s)")
    return QTableLink.from_config(cfg, shape, initial_sequence=first)


def _report(controller, link, args) -> None:
    """The run's counts: logged, and printed as one JSON object with --json."""
    s = controller.stats
    log.info("stopped: %d cycles, %d ok, %d failed %s, %d Q updates, %d saves (%d failed), "
             "board resets %s, reconnects %d", s.cycles, s.cycles_ok, s.failed_cycles,
             {k: v for k, v in s.failures.items() if v}, s.q_updates, s.saves, s.save_failures,
             s.board_resets, s.reconnects)
    summary = {"robot_id": controller.robot_id, "algo": args.algo, **s.summary()}
    if link is not None and hasattr(link, "ir_summary"):
        link.close()        # an exchange still open is counted, and the board's last errors
        summary.update(link.ir_summary())
        log.info("IR link: %s", link.ir_summary())
    elif link is not None:
        udp = link.stats.as_dict()
        udp["sent"] = link.send_stats.sent
        udp["send_errors"] = link.send_stats.errors
        log.info("Q-table link: %d accepted, dropped %s, %d kernel drops, %d sent, %d send "
                 "errors", udp["accepted"], udp["dropped"], udp["kernel_drops"], udp["sent"],
                 udp["send_errors"])
        summary["udp"] = udp
    if args.json:
        print(json.dumps({**summary, "version": kobot_version()}), flush=True)


def _open_camera(args, cfg, params):
    from kobot.controller.camera import (
        ArucoCamera,
        CameraError,
        CameraMissing,
        CameraWithSource,
        open_camera,
        parse_camera_spec,
    )
    from kobot.controller.landmarks import CameraIntrinsics, LandmarkDetector

    if cfg.camera_calibration_path is None:
        raise ValueError(f"{args.algo} needs the camera: set files.camera_calibration in "
                         f"{args.config} (docs/robot.md, 'Calibrating the camera')")
    ids = args.landmark_ids or tuple(range(params.n_landmarks))
    detector = LandmarkDetector(
        CameraIntrinsics.load(cfg.camera_calibration_path),
        LANDMARK_MARKER_LENGTH_M if args.marker_length_m is None else args.marker_length_m, ids,
        max_distance_m=LANDMARK_DETECTION_RANGE_M if args.camera_range_m is None else args.camera_range_m)
    camera_arg = "auto" if args.camera is None else args.camera
    spec = parse_camera_spec(camera_arg) if isinstance(camera_arg, str) else camera_arg
    try:
        source = open_camera(spec, size_px=detector.intrinsics.image_size_px)
    except CameraMissing as exc:   # hardware: exit 3, which the systemd unit retries
        raise HardwareError(str(exc)) from None
    except CameraError as exc:
        raise ValueError(str(exc)) from None
    log.info("camera: %s", spec)
    return CameraWithSource(ArucoCamera(detector, frame_source=source), source)


def _check_rnb_id(rnb, robot_id: int, algo: str) -> None:
    """Make the RnB board send this robot's ID. The board keeps it in RAM only (it starts at 0
    after every reset), so the config's robot_id is the lasting copy, written here at start."""
    from kobot.protocol.generated import rnb_map

    board_id = rnb.read_block(rnb_map.Config).robot_id
    if board_id == robot_id:
        return
    rnb.configure(robot_id=robot_id)  # CRC-checked, read back and compared
    log.info("the RnB board sent robot ID %d; set to %d from the config (the board forgets it "
             "at reset)", board_id, robot_id)
