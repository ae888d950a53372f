"""ctypes mirrors of kestrel's payloads (crate kestrel-types, layout version v1).

Each class carries the iceoryx2 type name of its Rust twin, so iceoryx2 accepts it as the
same type. Units are in the field names; stamps are CLOCK_MONOTONIC nanoseconds
(`time.clock_gettime_ns(time.CLOCK_MONOTONIC)`); quaternions are Hamilton, scalar first,
`world_from_body`.
"""

import ctypes

LIDAR_SCAN_CAPACITY = 4096
HEALTH_SOURCE_LEN = 64

MOTION_STATES = {0: "initialising", 1: "moving", 2: "standstill", 3: "degraded"}
EVENT_KINDS = {1: "standstill_began", 2: "standstill_ended"}


class _Payload(ctypes.Structure):
    _iox2_type_name = ""

    @classmethod
    def type_name(cls):
        return cls._iox2_type_name


class ImuSample(_Payload):
    """`kestrel.ImuSample.v1` on `<prefix>/imu/raw`."""

    _iox2_type_name = "kestrel.ImuSample.v1"
    _fields_ = [
        ("stamp_ns", ctypes.c_uint64),
        ("device_stamp_ns", ctypes.c_uint64),
        ("seq", ctypes.c_uint64),
        ("gyro_rad_s", ctypes.c_double * 3),
        ("accel_m_s2", ctypes.c_double * 3),
        ("mag_ut", ctypes.c_double * 3),
        ("temperature_c", ctypes.c_double),
        ("flags", ctypes.c_uint32),
        ("reserved", ctypes.c_uint32),
    ]


class RangeSample(_Payload):
    """`kestrel.RangeSample.v1` on `<prefix>/range/down`: one rangefinder distance along its beam."""

    _iox2_type_name = "kestrel.RangeSample.v1"
    _fields_ = [
        ("stamp_ns", ctypes.c_uint64),
        ("seq", ctypes.c_uint64),
        ("distance_m", ctypes.c_float),
        ("strength", ctypes.c_float),
        ("min_range_m", ctypes.c_float),
        ("max_range_m", ctypes.c_float),
        ("field_of_view_rad", ctypes.c_float),
        ("flags", ctypes.c_uint32),
    ]


class LidarScan(_Payload):
    """`kestrel.LidarScan.v1` on `<prefix>/lidar/scan`: angles CCW about +z from +x."""

    _iox2_type_name = "kestrel.LidarScan.v1"
    _fields_ = [
        ("stamp_ns", ctypes.c_uint64),
        ("device_stamp_ns", ctypes.c_uint64),
        ("seq", ctypes.c_uint64),
        ("duration_ns", ctypes.c_uint64),
        ("point_count", ctypes.c_uint32),
        ("flags", ctypes.c_uint32),
        ("time_offset_ns", ctypes.c_uint32 * LIDAR_SCAN_CAPACITY),
        ("angle_rad", ctypes.c_float * LIDAR_SCAN_CAPACITY),
        ("range_m", ctypes.c_float * LIDAR_SCAN_CAPACITY),
        ("intensity", ctypes.c_uint16 * LIDAR_SCAN_CAPACITY),
    ]


class Pose(_Payload):
    """`kestrel.Pose.v1` on `<prefix>/pose/live` (and inside `pose/corrected` chunks)."""

    _iox2_type_name = "kestrel.Pose.v1"
    _fields_ = [
        ("stamp_ns", ctypes.c_uint64),
        ("seq", ctypes.c_uint64),
        ("imu_seq", ctypes.c_uint64),
        ("world_from_body", ctypes.c_double * 4),
        ("position_m", ctypes.c_double * 3),
        ("velocity_m_s", ctypes.c_double * 3),
        ("source_stamp_ns", ctypes.c_uint64),
        ("motion_state", ctypes.c_uint32),
        ("correction_epoch", ctypes.c_uint32),
    ]


class PoseChunkHeader(_Payload):
    """`kestrel.PoseChunkHeader.v1`: user header of `<prefix>/pose/corrected`."""

    _iox2_type_name = "kestrel.PoseChunkHeader.v1"
    _fields_ = [
        ("seq", ctypes.c_uint64),
        ("first_stamp_ns", ctypes.c_uint64),
        ("last_stamp_ns", ctypes.c_uint64),
        ("pose_count", ctypes.c_uint32),
        ("correction_epoch", ctypes.c_uint32),
        ("chunk_index", ctypes.c_uint32),
        ("chunk_count", ctypes.c_uint32),
    ]


class MotionEvent(_Payload):
    """`kestrel.MotionEvent.v1` on `<prefix>/motion`."""

    _iox2_type_name = "kestrel.MotionEvent.v1"
    _fields_ = [
        ("stamp_ns", ctypes.c_uint64),
        ("seq", ctypes.c_uint64),
        ("event_time_ns", ctypes.c_uint64),
        ("phase_start_ns", ctypes.c_uint64),
        ("velocity_removed_m_s", ctypes.c_double * 3),
        ("kind", ctypes.c_uint32),
        ("source", ctypes.c_uint32),
        ("correction_epoch", ctypes.c_uint32),
        ("phase_samples", ctypes.c_uint32),
        ("reserved", ctypes.c_uint64),
    ]


class WorldPoint(_Payload):
    """`kestrel.WorldPoint.v1`: element of `<prefix>/points` and `<prefix>/map` chunks."""

    _iox2_type_name = "kestrel.WorldPoint.v1"
    _fields_ = [
        ("position_m", ctypes.c_float * 3),
        ("intensity", ctypes.c_float),
    ]


class PointChunkHeader(_Payload):
    """`kestrel.PointChunkHeader.v1`: user header of `<prefix>/points` and `<prefix>/map`."""

    _iox2_type_name = "kestrel.PointChunkHeader.v1"
    _fields_ = [
        ("seq", ctypes.c_uint64),
        ("first_stamp_ns", ctypes.c_uint64),
        ("last_stamp_ns", ctypes.c_uint64),
        ("scan_seq", ctypes.c_uint64),
        ("frame", ctypes.c_uint32),
        ("point_count", ctypes.c_uint32),
        ("correction_epoch", ctypes.c_uint32),
        # On map: the mapper's voxel edge, um; 0 on points.
        ("voxel_um", ctypes.c_uint32),
    ]


class Health(_Payload):
    """`kestrel.Health.v1` on `<prefix>/imu/health`, `<prefix>/lidar/health`, `<prefix>/bridge/health`, `<prefix>/estimator/health`, `<prefix>/mapper/health` and `<prefix>/recorder/health`."""

    _iox2_type_name = "kestrel.Health.v1"
    _fields_ = [
        ("stamp_ns", ctypes.c_uint64),
        ("seq", ctypes.c_uint64),
        ("frames_ok", ctypes.c_uint64),
        ("checksum_errors", ctypes.c_uint64),
        ("resyncs", ctypes.c_uint64),
        ("reconnects", ctypes.c_uint64),
        ("dropped", ctypes.c_uint64),
        ("state", ctypes.c_uint32),
        ("reserved", ctypes.c_uint32),
        ("source", ctypes.c_char * HEALTH_SOURCE_LEN),
    ]


class LinkHealth(_Payload):
    """`kestrel.LinkHealth.v1` on `<prefix>/mavlink/health`."""

    _iox2_type_name = "kestrel.LinkHealth.v1"
    _fields_ = [
        ("stamp_ns", ctypes.c_uint64),
        ("seq", ctypes.c_uint64),
        ("sent", ctypes.c_uint64),
        ("odometry_sent", ctypes.c_uint64),
        ("dropped", ctypes.c_uint64),
        ("write_errors", ctypes.c_uint64),
        ("frames_received", ctypes.c_uint64),
        ("checksum_errors", ctypes.c_uint64),
        ("autopilot_losses", ctypes.c_uint64),
        ("poses_refused", ctypes.c_uint64),
        ("time_offset_ns", ctypes.c_int64),
        ("timesync_rtt_ns", ctypes.c_uint64),
        ("state", ctypes.c_uint32),
        ("time_base", ctypes.c_uint32),
        ("reset_counter", ctypes.c_uint32),
        ("quality", ctypes.c_int32),
        ("autopilot_system_id", ctypes.c_uint32),
        ("reserved", ctypes.c_uint32),
        ("link", ctypes.c_char * HEALTH_SOURCE_LEN),
    ]


MAP_SAVE_PATH_LEN = 512
MAP_SAVE_MESSAGE_LEN = 240


class MapSaveRequest(_Payload):
    """`kestrel.MapSaveRequest.v1`: request of `<prefix>/map/save` (request-response)."""

    _iox2_type_name = "kestrel.MapSaveRequest.v1"
    _fields_ = [("path", ctypes.c_char * MAP_SAVE_PATH_LEN)]


class MapSaveResponse(_Payload):
    """`kestrel.MapSaveResponse.v1`: response of `<prefix>/map/save`."""

    _iox2_type_name = "kestrel.MapSaveResponse.v1"
    _fields_ = [
        ("ok", ctypes.c_uint32),
        ("reserved", ctypes.c_uint32),
        ("points", ctypes.c_uint64),
        ("message", ctypes.c_char * MAP_SAVE_MESSAGE_LEN),
    ]


# topic path -> (payload type, user header type or None for fixed-size samples)
TOPICS = {
    "imu/raw": (ImuSample, None),
    "lidar/scan": (LidarScan, None),
    "pose/live": (Pose, None),
    "pose/corrected": (Pose, PoseChunkHeader),
    "motion": (MotionEvent, None),
    "points": (WorldPoint, PointChunkHeader),
    "map": (WorldPoint, PointChunkHeader),
    "imu/health": (Health, None),
    "lidar/health": (Health, None),
    "mavlink/health": (LinkHealth, None),
    "bridge/health": (Health, None),
    "estimator/health": (Health, None),
    "mapper/health": (Health, None),
    "recorder/health": (Health, None),
    "range/down": (RangeSample, None),
    "range/health": (Health, None),
}


def service_name(prefix, topic):
    """The service name of `topic` under `prefix`, as kestrel_types::service_name makes it."""
    prefix = prefix.rstrip("/")
    return f"{prefix}/{topic}" if prefix else topic
