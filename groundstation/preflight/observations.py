"""What a preflight check collected from a lab: plain records, filled by the collection edge
(:mod:`groundstation.preflight.collect`) and judged by the pure checks (:mod:`groundstation.preflight.checks`), so
the checks can be tested on records written by hand.

Units: durations in seconds (floats); times named ``_us`` in integer microseconds — ``arrival_us`` on the ground
station's monotonic clock, ``arrival_unix_us`` on its wall clock (Unix time), ``stamp_us`` / ``time_us`` on the
sender's clock (a simulated world's simulated time, or a mocap bridge's capture clock); voltages in V; battery
charge as a fraction 0…1; positions in m, world ENU; latitude and longitude in degrees, altitude in m.
"""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass(frozen=True)
class Heartbeat:
    """A HEARTBEAT as it arrived (MAVLink's enums as numbers)."""

    sysid: int
    compid: int
    mav_type: int  # MAV_TYPE (2: quadrotor)
    autopilot: int  # MAV_AUTOPILOT (12: PX4, 3: ArduPilot)
    base_mode: int  # MAV_MODE_FLAG bits (128: armed)
    custom_mode: int  # the autopilot's own mode number
    system_status: int  # MAV_STATE


@dataclass(frozen=True)
class ParamReading:
    """One parameter read back with PARAM_REQUEST_READ: its value, or why there is none."""

    value: float | None
    error: str | None = None


@dataclass(frozen=True)
class TimesyncSample:
    """One TIMESYNC round trip."""

    rtt_s: float  # request sent → answer received, on the ground station's clock
    offset_s: float  # the ground station's clock − the vehicle's, at the middle of the round trip (as the mocap's)


@dataclass(frozen=True)
class Battery:
    """What SYS_STATUS and BATTERY_STATUS said, newest of each (None: not reported)."""

    voltage: float | None = None  # V, SYS_STATUS voltage_battery
    remaining: float | None = None  # 0…1, SYS_STATUS battery_remaining (or BATTERY_STATUS's without SYS_STATUS)
    cells: tuple[float, ...] = ()  # V, BATTERY_STATUS voltages of the cells reported
    source: str = ""  # the messages heard, e.g. "SYS_STATUS, BATTERY_STATUS"


@dataclass
class VehicleObservation:
    """One vehicle of the lab as its drone manager saw it."""

    name: str
    profile: str  # the lab file's mavlink.profile: px4 | ardupilot
    sysid: int  # the lab file's (default: the vehicle's number)
    address: tuple[str, int]  # where its MAVLink was sent
    listen: tuple[str, int]  # the ground station's port for it (its API port)
    waited_s: float = 0.0  # how long the check waited for its first heartbeat
    link_error: str | None = None  # its port could not be opened (nothing else was tried)
    heartbeat: Heartbeat | None = None  # the newest from the lab's sysid, not a ground station's
    heartbeats: int = 0  # how many of those arrived
    heartbeat_span_s: float = 0.0  # first to last of them
    others: dict[int, Heartbeat] = field(default_factory=dict)  # sysid → newest heartbeat of another system heard
    params: dict[str, ParamReading] = field(default_factory=dict)
    origin: tuple[float, float, float] | None = None  # GPS_GLOBAL_ORIGIN: lat [deg], lon [deg], alt [m]
    origin_requested: bool = False  # MAV_CMD_REQUEST_MESSAGE(GPS_GLOBAL_ORIGIN) was sent
    origin_note: str | None = None  # what the request got back (its COMMAND_ACK, or none)
    battery: Battery = Battery()
    timesync: list[TimesyncSample] = field(default_factory=list)
    timesync_sent: int = 0
    measured_s: float = 0.0  # how long its telemetry was listened to after the first heartbeat


@dataclass(frozen=True)
class FrameArrival:
    """One mocap frame as it arrived."""

    seq: int
    stamp_us: int  # the frame's stamp, the sender's clock
    arrival_us: int  # our monotonic clock
    arrival_unix_us: int  # our wall clock


@dataclass(frozen=True)
class ClockArrival:
    """One ``sim/clock`` message (a simulated world's) as it arrived."""

    tick: int
    time_us: int  # simulated time of the tick
    lockstep: bool
    mocap_frames: int  # mocap frames the world published before this message
    arrival_us: int  # our monotonic clock


@dataclass(frozen=True)
class BodyObservation:
    """One body the lab names, as the mocap intake tracked it."""

    frames: int  # frames it was measured in (a finite pose)
    position: tuple[float, float, float] | None  # m, world ENU, the last filtered position (None: never seen)


@dataclass
class MocapObservation:
    """The lab's ``mocap/frame`` stream (and ``sim/clock``, from a simulated world) over the collection."""

    endpoint: str
    prefix: str
    started_us: int = 0  # the subscription, our monotonic clock
    ended_us: int = 0  # the end of listening
    error: str | None = None  # the zenoh session could not be opened
    frames: list[FrameArrival] = field(default_factory=list)
    clocks: list[ClockArrival] = field(default_factory=list)
    bodies: dict[str, BodyObservation] = field(default_factory=dict)  # every body the lab names
    unknown_bodies: tuple[str, ...] = ()  # in the frames, not in the lab
    gaps: int = 0  # frames missing from the sequence numbers
    malformed: int = 0  # samples that were no mocap frame

    @property
    def listened_s(self) -> float:
        return max(self.ended_us - self.started_us, 0) * 1e-6


@dataclass
class Observations:
    """Everything one check collected."""

    vehicles: dict[str, VehicleObservation]  # in the lab's order
    mocap: MocapObservation
    duration_s: float  # the measurement window asked for (--duration)
    timeout_s: float  # the longest wait for a first heartbeat (--timeout)
