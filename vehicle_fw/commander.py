"""Arming, flight modes and failsafes (PX4's "commander"), on the firmware clock.

States: disarmed; armed and idle (motors at MOT_IDLE, nothing controlled); OFFBOARD (attitude setpoints from a
ground station); HOLD (on-board position hold on mocap); LAND (commanded, or the failsafe FAILSAFE_LAND: level
attitude, controlled descent, disarm on the ground). As in PX4 the navigation mode can be chosen while disarmed
and takes effect on arming.

Rules (architecture.md §5, issue 3):
- Arming is refused, with a reason, unless the estimate is healthy (mocap fresh), the tilt is below COM_ARM_TILT and
  the parameters are sane; in OFFBOARD it also needs a live setpoint stream. Disarming in the air needs force.
- OFFBOARD is accepted only while setpoints are streaming: the newest within COM_OF_LOSS_T (0.5 s, i.e. a stream of
  at least 2 Hz), as PX4 checks it. MAVSDK sends one setpoint and then asks for the mode before its 20 Hz stream
  has produced a second, so requiring two would refuse MAVSDK at random; a stream that then falls below 2 Hz ends
  in the failsafe.
- In OFFBOARD, losing setpoints for COM_OF_LOSS_T, the GCS heartbeat for COM_DL_LOSS_T (once one was seen) or the
  mocap estimate switches to FAILSAFE_LAND. In HOLD, losing mocap does too.
- Armed and idle for COM_DISARM_PRFLT without a takeoff disarms.

PX4 custom_mode encoding (architecture.md §5): custom_mode = main_mode << 16 | sub_mode << 24; OFFBOARD = 6 << 16.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

from numba import njit

from vehicle_fw.state import (
    EV_DISARMED_LANDED,
    EV_DISARMED_NO_TAKEOFF,
    EV_FAILSAFE,
    FAILSAFE_TEXT,
    Failsafe,
    NavMode,
    new_config,
    new_state,
)

PX4_MAIN_AUTO = 4
PX4_MAIN_OFFBOARD = 6
PX4_SUB_AUTO_READY = 1
PX4_SUB_AUTO_LOITER = 3
PX4_SUB_AUTO_LAND = 6

# Plain integers for the compiled code (numba freezes module globals as constants).
_READY, _OFFBOARD, _HOLD, _LAND = int(NavMode.READY), int(NavMode.OFFBOARD), int(NavMode.HOLD), int(NavMode.LAND)
_OFFBOARD_LOST, _GCS_LOST, _MOCAP_LOST = int(Failsafe.OFFBOARD_LOST), int(Failsafe.GCS_LOST), int(Failsafe.MOCAP_LOST)


class Result(enum.IntEnum):
    """MAV_RESULT values."""

    ACCEPTED = 0
    TEMPORARILY_REJECTED = 1
    DENIED = 2
    UNSUPPORTED = 3
    FAILED = 4


def px4_custom_mode(mode: NavMode) -> int:
    main, sub = {
        NavMode.READY: (PX4_MAIN_AUTO, PX4_SUB_AUTO_READY),
        NavMode.OFFBOARD: (PX4_MAIN_OFFBOARD, 0),
        NavMode.HOLD: (PX4_MAIN_AUTO, PX4_SUB_AUTO_LOITER),
        NavMode.LAND: (PX4_MAIN_AUTO, PX4_SUB_AUTO_LAND),
    }[mode]
    return (main << 16) | (sub << 24)


def nav_mode_for(main: int, sub: int) -> NavMode | None:
    """The mode a PX4 (main, sub) request selects, or None if this firmware does not fly it."""
    if main == PX4_MAIN_OFFBOARD:
        return NavMode.OFFBOARD
    if main == PX4_MAIN_AUTO:
        return {
            PX4_SUB_AUTO_LOITER: NavMode.HOLD,
            PX4_SUB_AUTO_LAND: NavMode.LAND,
            PX4_SUB_AUTO_READY: NavMode.READY,
        }.get(sub)
    return None


@dataclass
class CommanderConfig:
    offboard_loss_timeout: float = 0.5  # s, COM_OF_LOSS_T
    gcs_loss_timeout: float = 5.0  # s, COM_DL_LOSS_T
    disarm_preflight: float = 10.0  # s, COM_DISARM_PRFLT (0 = never)
    max_arm_tilt_deg: float = 30.0  # deg, COM_ARM_TILT


# --- the periodic checks, compiled: they run inside every 800 Hz step ---------------------------------------------
@njit(cache=True)
def enter_failsafe(st, reason):
    s = st[0]
    s.failsafe = reason
    s.mode = _LAND
    return EV_FAILSAFE


@njit(cache=True)
def disarm(st):
    s = st[0]
    s.armed = False
    s.armed_at = math.nan
    if s.mode == _LAND:
        s.mode = _READY


@njit(cache=True)
def update(st, cfg, t, estimator_healthy, in_air):
    """Apply the timeouts at firmware time t [s]; returns the events (vehicle_fw.state.EV_*) they caused."""
    s, c = st[0], cfg[0]
    if not s.armed:
        return 0
    if in_air:
        s.took_off = True
    if s.mode == _OFFBOARD:
        if math.isnan(s.last_setpoint) or t - s.last_setpoint > c.offboard_loss_timeout:
            return enter_failsafe(st, _OFFBOARD_LOST)
        if not math.isnan(s.last_gcs_heartbeat) and t - s.last_gcs_heartbeat > c.gcs_loss_timeout:
            return enter_failsafe(st, _GCS_LOST)
        if not estimator_healthy:
            return enter_failsafe(st, _MOCAP_LOST)
    elif s.mode == _HOLD:
        if not estimator_healthy:
            return enter_failsafe(st, _MOCAP_LOST)
    elif (
        s.mode == _READY
        and not s.took_off
        and c.disarm_preflight > 0
        and not math.isnan(s.armed_at)
        and t - s.armed_at > c.disarm_preflight
    ):
        disarm(st)
        return EV_DISARMED_NO_TAKEOFF
    return 0


class Commander:
    """Arming, modes and failsafes on a firmware state record; requests are handled here, the periodic checks by
    :func:`update` inside the compiled step. Events for STATUSTEXT collect in :attr:`events`."""

    def __init__(self, config: CommanderConfig | None = None, state=None, cfg=None):
        self._st = new_state() if state is None else state
        self._cfg = new_config() if cfg is None else cfg
        self._s, self._c = self._st[0], self._cfg[0]
        self.config = config or CommanderConfig()
        self.events: list[tuple[int, str]] = []  # (MAV_SEVERITY, text) for STATUSTEXT

    # --- the record's fields ----------------------------------------------------------------------------------
    @property
    def config(self) -> CommanderConfig:
        return self._config

    @config.setter
    def config(self, config: CommanderConfig) -> None:
        self._config = config
        c = self._c
        c["offboard_loss_timeout"], c["gcs_loss_timeout"] = config.offboard_loss_timeout, config.gcs_loss_timeout
        c["disarm_preflight"], c["max_arm_tilt_deg"] = config.disarm_preflight, config.max_arm_tilt_deg

    @property
    def armed(self) -> bool:
        return bool(self._s["armed"])

    @armed.setter
    def armed(self, value: bool) -> None:
        self._s["armed"] = value

    @property
    def mode(self) -> NavMode:
        return NavMode(int(self._s["mode"]))

    @mode.setter
    def mode(self, mode: NavMode) -> None:
        self._s["mode"] = int(mode)

    @property
    def failsafe(self) -> str | None:
        """Why the vehicle is in FAILSAFE_LAND, if it is."""
        return FAILSAFE_TEXT.get(Failsafe(int(self._s["failsafe"])))

    @property
    def took_off(self) -> bool:
        return bool(self._s["took_off"])

    # --- inputs -----------------------------------------------------------------------------------------------
    def setpoint_received(self, t: float) -> None:
        self._s["last_setpoint"] = t

    def gcs_heartbeat(self, t: float) -> None:
        self._s["last_gcs_heartbeat"] = t

    def clock_restarted(self) -> None:
        """Forget timestamps taken on a previous time base."""
        s = self._s
        s["last_setpoint"] = s["last_gcs_heartbeat"] = s["armed_at"] = math.nan

    def offboard_stream_ok(self, t: float) -> bool:
        last = float(self._s["last_setpoint"])
        return 0.0 <= t - last <= self.config.offboard_loss_timeout  # False for NaN

    def _say(self, severity: int, text: str) -> None:
        self.events.append((severity, text[:50]))

    # --- requests ---------------------------------------------------------------------------------------------
    def request_arm(self, t: float, estimator_healthy: bool, tilt_deg: float, params_problem: str | None) -> Result:
        if self.armed:
            return Result.ACCEPTED
        reason = None
        if params_problem:
            reason = f"params: {params_problem}"
        elif not estimator_healthy:
            reason = "estimator not healthy (no mocap)"
        elif tilt_deg > self.config.max_arm_tilt_deg:
            reason = f"tilt {tilt_deg:.0f} deg > {self.config.max_arm_tilt_deg:.0f}"
        elif self.mode is NavMode.OFFBOARD and not self.offboard_stream_ok(t):
            reason = "offboard: no setpoint stream"
        elif self.mode is NavMode.LAND:
            reason = "landing in progress"
        if reason:
            self._say(4, f"Arming denied: {reason}")
            return Result.DENIED
        s = self._s
        s["armed"], s["armed_at"], s["took_off"], s["failsafe"] = True, t, False, Failsafe.NONE
        self._say(6, "Armed")
        return Result.ACCEPTED

    def request_disarm(self, in_air: bool, force: bool) -> Result:
        if not self.armed:
            return Result.ACCEPTED
        if in_air and not force:
            self._say(4, "Disarm denied: in air (use force)")
            return Result.DENIED
        self.disarm("by command")
        return Result.ACCEPTED

    def disarm(self, why: str) -> None:
        if self.armed:
            self._say(6, f"Disarmed {why}")
        disarm(self._st)

    def request_mode(self, mode: NavMode | None, t: float, position_ok: bool) -> Result:
        if mode is None:
            return Result.UNSUPPORTED
        if mode is self.mode:
            return Result.ACCEPTED
        if mode is NavMode.READY and self.armed:
            return Result.DENIED  # idle is not a flight mode: it would drop a flying vehicle
        if self.failsafe and mode is not NavMode.LAND:
            self._say(4, f"Mode denied: failsafe ({self.failsafe})")
            return Result.DENIED
        if mode is NavMode.OFFBOARD and not self.offboard_stream_ok(t):
            self._say(4, "Offboard denied: stream setpoints first")
            return Result.DENIED
        if mode is NavMode.HOLD and not position_ok:
            self._say(4, "Hold denied: no position estimate")
            return Result.DENIED
        self.mode = mode
        self._say(6, f"Mode {mode.name.lower()}")
        return Result.ACCEPTED

    # --- periodic checks --------------------------------------------------------------------------------------
    def update(self, t: float, estimator_healthy: bool, in_air: bool) -> None:
        """Apply the timeouts at firmware time t (the compiled step calls :func:`update` itself)."""
        self.report(update(self._st, self._cfg, t, estimator_healthy, in_air))

    def report(self, events: int) -> None:
        """Turn the events of a compiled step into STATUSTEXT lines."""
        if events & EV_FAILSAFE:
            self._say(2, f"Failsafe: {self.failsafe}, landing")
        if events & EV_DISARMED_NO_TAKEOFF:
            self._say(6, "Disarmed (no takeoff)")
        if events & EV_DISARMED_LANDED:
            self._say(6, "Disarmed (landed)")

    def enter_failsafe(self, reason: Failsafe) -> None:
        self.report(enter_failsafe(self._st, int(reason)))

    def drain_events(self) -> list[tuple[int, str]]:
        out, self.events = self.events, []
        return out
