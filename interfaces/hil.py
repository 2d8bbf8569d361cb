"""The world ↔ firmware HIL link: PX4's simulator messages over UDP and the flags Skyhook adds (architecture.md §2, §7).

The world binds UDP 4560+i for vehicle i; the firmware announces itself with HEARTBEAT (once a second until the
world answers). Each HIL_SENSOR (time_usec = simulated time [µs], gyro [rad/s] and specific force [m/s²] in body
FRD) runs exactly one firmware step and is answered by one HIL_ACTUATOR_CONTROLS with the same time_usec:
controls[0..3] the motor commands 0..1, controls[4] the electromagnet 0/1, mode = CUSTOM_MODE_ENABLED (+128 armed),
flags bit 0 (:data:`LOCKSTEP_FLAG`) in lockstep. The world may also forward the vehicle's own mocap pose on the
link as ODOMETRY (frame LOCAL_NED, child BODY_FRD, velocities NaN, time_usec the capture time). The wire codec is
:mod:`interfaces.mavlink_codec`.

Synchronised MAVLink I/O (lockstep only): a lockstep world sets :data:`SYNC_FLAG` in HIL_SENSOR.fields_updated once
per ground-station tick. A firmware that has seen it handles MAVLink input and sends MAVLink output only on such
steps — input before the step, output before its reply — which makes what crosses the ground-station link
reproducible (docs/interfaces.md, the lockstep protocol).
"""

SENSOR_FIELDS = 0x1FFF  # HIL_SENSOR.fields_updated: accel, gyro, mag, pressures, altitude, temperature
SYNC_FLAG = 1 << 30  # fields_updated bit 30 (unassigned in HIL_SENSOR_UPDATED_FLAGS): a MAVLink I/O point
LOCKSTEP_FLAG = 1  # HIL_ACTUATOR_CONTROLS.flags bit 0
COMPONENT_WORLD = 200  # the world's component id on the link
