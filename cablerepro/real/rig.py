"""`RealRig`: the Dynamixel arm and the RealSense camera behind the `Rig` interface.

Safety: `move(target, unit="deg")` (or unit="normalised") validates the target in
`Rig.validate_target` (the joint range and, for this rig, the workspace) before any packet is
sent (the driver checks it and the ticks again); the unit must be named, so normalised joints
cannot reach the arm as degrees.  Torque goes off on
`close()`, on any exception while the rig works (the exception is then re-raised) and on
Ctrl-C; SIGTERM and SIGHUP are turned into KeyboardInterrupt while the rig is open, so a
`kill` also switches torque off.  A process that exits without closing still switches
torque off from an `atexit` hook.
"""

from __future__ import annotations

import atexit
import contextlib
import signal
import threading
import time
from collections.abc import Iterator, Sequence

import numpy as np

from ..kinematics import JOINT_LIMIT_DEG
from ..rig import Observation, Rig
from .bus import log
from .camera import Camera
from .dynamixel import ArmDriver
from .faults import DynamixelError, TorqueOffError, torque_report


class RigFaultError(RuntimeError):
    """The rig stopped (torque off) after a fault; `reset()` re-arms it."""


def _interrupt(signum, frame):  # noqa: ARG001 - signal handler signature
    raise KeyboardInterrupt(f"signal {signal.Signals(signum).name}")


_STOP_SIGNALS = {signal.SIGINT, signal.SIGTERM, signal.SIGHUP}


@contextlib.contextmanager
def _signals_held() -> Iterator[None]:
    """Hold Ctrl-C and termination signals while torque goes off, so a second Ctrl-C cannot
    cut the shutdown short; they are delivered afterwards."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = signal.pthread_sigmask(signal.SIG_BLOCK, _STOP_SIGNALS)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


class RealRig(Rig):
    """The paper's rig.  Moves are fast (the servo profile), then the rig waits until the
    servos report the goal reached, waits `settle_s` for the cable, and observes no sooner
    than `cadence_s` after the command started (1 s: the paper's 1 Hz).  With `camera=None`
    the rig is arm-only (calibration steps): `move_joints` works, `move`/`observe` refuse.

    Targets must name their unit and keep the end-effector inside the workspace; the range
    of motion is the driver's (at most [-90, 90] deg per joint)."""

    check_workspace = True
    default_unit = None

    def __init__(self, arm: ArmDriver, camera: Camera | None, *, settle_s: float = 0.5,
                 cadence_s: float = 1.0, motion_timeout_s: float = 5.0,
                 home_deg: Sequence[float] = (0.0, 0.0, 0.0), handle_signals: bool = True) -> None:
        self.arm, self.camera = arm, camera
        self.joint_limit_deg = min(JOINT_LIMIT_DEG, float(arm.limit_deg))
        self.settle_s, self.cadence_s = float(settle_s), float(cadence_s)
        self.motion_timeout_s = float(motion_timeout_s)
        self.home_deg = self.validate_target(home_deg, unit="deg")
        self.handle_signals = handle_signals
        self._old_handlers: dict[int, object] = {}
        self._open = False
        self._faulted = False

    # --- lifecycle ------------------------------------------------------------------
    def open(self) -> RealRig:
        """Connect the arm (torque on) and start the camera."""
        self._install_signals()
        atexit.register(self.close)
        self._open = True
        try:
            self.arm.open()
            if self.camera is not None:
                self.camera.start()
        except BaseException as e:
            try:
                self.close()
            except TorqueOffError as t:  # the error that stopped the opening comes first
                e.add_note(str(t))
            raise
        return self

    def close(self) -> None:
        """Torque off, camera off, signal handlers restored.  A torque-off that fails is
        raised (`TorqueOffError`, naming the servos that may still hold torque) once the
        camera and the signals are back; closing a closed rig does nothing."""
        if not self._open:
            return
        self._open = False
        try:
            with _signals_held():
                self.arm.close()
        finally:
            try:
                if self.camera is not None:
                    self.camera.stop()
            finally:
                self._restore_signals()
                atexit.unregister(self.close)

    def _install_signals(self) -> None:
        if not self.handle_signals or threading.current_thread() is not threading.main_thread():
            return
        for sig in (signal.SIGTERM, signal.SIGHUP):
            self._old_handlers[sig] = signal.signal(sig, _interrupt)

    def _restore_signals(self) -> None:
        for sig, old in self._old_handlers.items():
            with contextlib.suppress(ValueError, TypeError):
                signal.signal(sig, old)
        self._old_handlers.clear()

    @contextlib.contextmanager
    def _guard(self) -> Iterator[None]:
        """Any exception (Ctrl-C included) while working switches torque off first."""
        if not self._open:
            raise RigFaultError("the rig is closed")
        try:
            yield
        except BaseException as e:
            self._faulted = True
            if getattr(e, "torque_faults", None) is None:  # the driver did not switch off yet
                with _signals_held():
                    faults = self.arm.torque_off_best_effort()
                report = torque_report(faults, self.arm.holding)
                (log.error if self.arm.holding else log.warning)("rig fault: %s; %s", e, report)
                if isinstance(e, DynamixelError):
                    e.add_torque_report(faults, self.arm.holding)
                else:
                    with contextlib.suppress(AttributeError, TypeError):
                        e.torque_faults, e.holding = faults, self.arm.holding
                    e.add_note(report)
            raise

    def _need_camera(self) -> Camera:
        if self.camera is None:
            raise RigFaultError("this rig was opened arm-only (open_rig(..., arm_only=True)): "
                                "it has no camera to observe with; use move_joints()")
        return self.camera

    # --- Rig interface ----------------------------------------------------------------
    def reset(self, seed: int | None = None) -> Observation:
        """Re-arm after a fault (torque on) and move to `home_deg`.  The real rig cannot be
        seeded; `seed` is accepted for the interface and ignored.  After a hardware error
        (overload, overheating) the servo must be rebooted first: `reboot()`."""
        del seed
        self._need_camera()
        self.rearm()
        return self.move(self.home_deg, unit="deg")

    def rearm(self) -> None:
        """Torque on again after a fault (the servos are configured again)."""
        with self._guard():
            if self._faulted or not self.arm.torque_on:
                self.arm.configure()
                self._faulted = False

    def reboot(self, ids: Sequence[int] | None = None) -> None:
        """Reboot the servos (protocol 2.0 Reboot; default all) to clear a latched hardware
        error; torque stays off until `reset()`.  Remove the cause first."""
        if not self._open:
            raise RigFaultError("the rig is closed")
        self._faulted = True  # whatever happens, reset() configures again
        with _signals_held():
            self.arm.reboot(ids)

    def observe(self) -> Observation:
        camera = self._need_camera()
        with self._guard():
            joints = self.arm.present_deg()
            return camera.observe(joints)

    def _move(self, target_deg) -> Observation:
        """The hook of `Rig.move` (which has validated the target and its unit: a target
        without the unit, or of any type but real numbers, never gets here): move, wait for
        the arm and the cable, observe."""
        camera = self._need_camera()
        self._drive(target_deg)
        with self._guard():
            return camera.observe(self.arm.present_deg())

    def move_joints(self, target, *, unit: str | None = None) -> np.ndarray:
        """The arm part of `move` (no camera): validate, move, wait `settle_s`; returns the
        measured joint angles (deg)."""
        target_deg = self.validate_target(target, unit)
        self._drive(target_deg)
        return self.joints

    def _drive(self, target_deg: np.ndarray) -> None:
        if self._faulted:
            raise RigFaultError("the rig stopped after a fault; call reset() first")
        with self._guard():
            start = time.monotonic()
            self.arm.move_to(target_deg, unit="deg", timeout_s=self.motion_timeout_s)
            wait = max(self.settle_s, self.cadence_s - (time.monotonic() - start))
            time.sleep(wait)

    @property
    def joints(self) -> np.ndarray:
        with self._guard():
            return self.arm.present_deg()
