"""The lab's port and MAVLink-identity rules (docs/architecture.md §5), for every process that opens or addresses
one: vehicle i (1-based) is MAVLink system i, its firmware binds UDP 14580+i, streams to 14540+i (the ground
station's or MAVSDK's port for it, as PX4's offboard API port) and to 14550 (QGroundControl, MAVProxy), and talks
to the world on UDP 4560+i. A run adds one offset to every port; the zenoh endpoint is TCP 7447 + offset.
"""

from __future__ import annotations

MAV_BASE = 14580  # + i: the firmware's MAVLink socket
API_BASE = 14540  # + i: the ground station's (or MAVSDK's) port for vehicle i
HIL_BASE = 4560  # + i: the world's HIL socket for vehicle i
GCS_PORT = 14550  # QGroundControl / MAVProxy, shared by every vehicle and run
ZENOH_BASE_PORT = 7447
RELAY_FW_BASE = 15540  # + i: an impairment relay's firmware side for vehicle i (fleet.impairment)
RELAY_GS_BASE = 15580  # + i: its ground-station side
VIEW_PORT = 8090  # TCP: the live view's web page (fleet view), + the run's offset
FOXGLOVE_PORT = 8765  # TCP: the Foxglove WebSocket server (fleet view --foxglove), + the run's offset

GS_SYSID, GS_COMPID = 246, 190  # the ground station's MAVLink identity (never 255 or 0: QGroundControl's and "any")


def mav_port(instance: int) -> int:
    return MAV_BASE + instance


def api_port(instance: int) -> int:
    return API_BASE + instance


def hil_port(instance: int) -> int:
    return HIL_BASE + instance


def relay_ports(instance: int) -> tuple[int, int]:
    """The (firmware side, ground-station side) ports of vehicle ``instance``'s impairment relay, before the offset."""
    return RELAY_FW_BASE + instance, RELAY_GS_BASE + instance
