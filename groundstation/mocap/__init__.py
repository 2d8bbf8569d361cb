"""Bridges from real motion-capture systems to the lab's ``mocap/frame`` (docs/mocap-bridges.md).

``bridge`` is the core (source samples in, mocap frames and statistics out, no I/O); ``qualisys`` (QTM's real-time
server, over qtm-rt) and ``motioncapture_source`` (Vicon, OptiTrack, VRPN and a mock, over IMRCLab's motioncapture)
are the edges; ``publisher`` puts the frames on zenoh, ``status`` prints and writes the figures, ``cli`` is
``groundstation mocap``.
"""

# What `groundstation mocap`'s parser offers, here so that building it imports no bridge (numba, the extras).
QTM_PORT = 22223  # QTM's RT server, little-endian
QTM_RT_VERSION = "1.25"  # the RT protocol version asked for (qtm-rt's latest)
MOTIONCAPTURE_SYSTEMS = ("vicon", "optitrack", "vrpn", "mock")  # motioncapture.connect's types
