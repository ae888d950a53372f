/*
 * kestrel_types.h: C/C++ mirrors of kestrel's shared-memory payloads (crate kestrel-types).
 *
 * Every struct here is byte-for-byte the Rust #[repr(C)] type of the same name; the test
 * `c_header_matches_rust_layout` compiles this header and checks every size and offset.
 * A client attaches to a service with the payload type below and the iceoryx2 type name in
 * its comment (e.g. "kestrel.ImuSample.v1"). Units are in the field names; stamps are
 * CLOCK_MONOTONIC nanoseconds; quaternions are Hamilton, scalar first, world_from_body.
 */
#ifndef KESTREL_TYPES_H
#define KESTREL_TYPES_H

#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#define KESTREL_LIDAR_SCAN_CAPACITY 4096
#define KESTREL_HEALTH_SOURCE_LEN 64

/* ImuSample.flags */
#define KESTREL_IMU_GYRO_VALID (1u << 0)
#define KESTREL_IMU_ACCEL_VALID (1u << 1)
#define KESTREL_IMU_MAG_VALID (1u << 2)
#define KESTREL_IMU_TEMPERATURE_VALID (1u << 3)
#define KESTREL_IMU_DEVICE_STAMP_VALID (1u << 4)
#define KESTREL_IMU_GYRO_SATURATED (1u << 8)
#define KESTREL_IMU_ACCEL_SATURATED (1u << 9)
#define KESTREL_IMU_MAG_SATURATED (1u << 10)

/* LidarScan.flags */
#define KESTREL_SCAN_INTENSITY_VALID (1u << 0)
#define KESTREL_SCAN_INCOMPLETE (1u << 1)

/* Pose.motion_state */
#define KESTREL_MOTION_INITIALISING 0u
#define KESTREL_MOTION_MOVING 1u
#define KESTREL_MOTION_STANDSTILL 2u
/* moving after a gap in the IMU data: position and heading not to be trusted until the next standstill */
#define KESTREL_MOTION_DEGRADED 3u

/* MotionEvent.kind and .source */
#define KESTREL_EVENT_STANDSTILL_BEGAN 1u
#define KESTREL_EVENT_STANDSTILL_ENDED 2u
#define KESTREL_STANDSTILL_LIDAR 1u
#define KESTREL_STANDSTILL_IMU 2u
#define KESTREL_STANDSTILL_BOTH 3u

/* PointChunkHeader.frame */
#define KESTREL_FRAME_WORLD 1u
#define KESTREL_FRAME_BODY 2u
#define KESTREL_FRAME_LIDAR 3u

/* Health.state */
#define KESTREL_HEALTH_STARTING 0u
#define KESTREL_HEALTH_OK 1u
#define KESTREL_HEALTH_DEGRADED 2u
#define KESTREL_HEALTH_DISCONNECTED 3u

/* RangeSample.flags */
#define KESTREL_RANGE_VALID (1u << 0)

/* LinkHealth.time_base */
#define KESTREL_TIME_BASE_COMPANION 0u
#define KESTREL_TIME_BASE_AUTOPILOT 1u

/* "kestrel.ImuSample.v1" on <prefix>/imu/raw; 112 bytes. */
typedef struct kestrel_ImuSample {
    uint64_t stamp_ns;
    uint64_t device_stamp_ns;
    uint64_t seq;
    double gyro_rad_s[3];
    double accel_m_s2[3];
    double mag_ut[3];
    double temperature_c;
    uint32_t flags;
    uint32_t reserved;
} kestrel_ImuSample;

/* "kestrel.RangeSample.v1" on <prefix>/range/down; 40 bytes. One rangefinder distance along its beam. */
typedef struct kestrel_RangeSample {
    uint64_t stamp_ns;
    uint64_t seq;
    float distance_m;
    float strength;
    float min_range_m;
    float max_range_m;
    float field_of_view_rad;
    uint32_t flags;
} kestrel_RangeSample;

/* "kestrel.LidarScan.v1" on <prefix>/lidar/scan; 57384 bytes. Angles CCW about +z from +x. */
typedef struct kestrel_LidarScan {
    uint64_t stamp_ns;
    uint64_t device_stamp_ns;
    uint64_t seq;
    uint64_t duration_ns;
    uint32_t point_count;
    uint32_t flags;
    uint32_t time_offset_ns[KESTREL_LIDAR_SCAN_CAPACITY];
    float angle_rad[KESTREL_LIDAR_SCAN_CAPACITY];
    float range_m[KESTREL_LIDAR_SCAN_CAPACITY];
    uint16_t intensity[KESTREL_LIDAR_SCAN_CAPACITY];
} kestrel_LidarScan;

/* "kestrel.Pose.v1" on <prefix>/pose/live (and the slice element of pose/corrected); 120 bytes. */
typedef struct kestrel_Pose {
    uint64_t stamp_ns;
    uint64_t seq;
    uint64_t imu_seq;
    double world_from_body[4]; /* w, x, y, z */
    double position_m[3];
    double velocity_m_s[3];
    uint64_t source_stamp_ns;
    uint32_t motion_state;
    uint32_t correction_epoch;
} kestrel_Pose;

/* "kestrel.PoseChunkHeader.v1": user header of <prefix>/pose/corrected; 40 bytes. */
typedef struct kestrel_PoseChunkHeader {
    uint64_t seq;
    uint64_t first_stamp_ns;
    uint64_t last_stamp_ns;
    uint32_t pose_count;
    uint32_t correction_epoch;
    uint32_t chunk_index;
    uint32_t chunk_count;
} kestrel_PoseChunkHeader;

/* "kestrel.MotionEvent.v1" on <prefix>/motion; 80 bytes. */
typedef struct kestrel_MotionEvent {
    uint64_t stamp_ns;
    uint64_t seq;
    uint64_t event_time_ns;
    uint64_t phase_start_ns;
    double velocity_removed_m_s[3];
    uint32_t kind;
    uint32_t source;
    uint32_t correction_epoch;
    uint32_t phase_samples;
    uint64_t reserved;
} kestrel_MotionEvent;

/* "kestrel.WorldPoint.v1": slice element of <prefix>/points and <prefix>/map; 16 bytes. */
typedef struct kestrel_WorldPoint {
    float position_m[3];
    float intensity;
} kestrel_WorldPoint;

/* "kestrel.PointChunkHeader.v1": user header of <prefix>/points and <prefix>/map; 48 bytes. */
typedef struct kestrel_PointChunkHeader {
    uint64_t seq;
    uint64_t first_stamp_ns;
    uint64_t last_stamp_ns;
    uint64_t scan_seq;
    uint32_t frame;
    uint32_t point_count;
    uint32_t correction_epoch;
    /* On map: the mapper's voxel edge, um (0 from mappers before it); 0 on points. */
    uint32_t voxel_um;
} kestrel_PointChunkHeader;

/* "kestrel.Health.v1" on <prefix>/imu/health, <prefix>/lidar/health, <prefix>/bridge/health, <prefix>/estimator/health, <prefix>/mapper/health and <prefix>/recorder/health; 128 bytes. */
typedef struct kestrel_Health {
    uint64_t stamp_ns;
    uint64_t seq;
    uint64_t frames_ok;
    uint64_t checksum_errors;
    uint64_t resyncs;
    uint64_t reconnects;
    uint64_t dropped;
    uint32_t state;
    uint32_t reserved;
    char source[KESTREL_HEALTH_SOURCE_LEN]; /* UTF-8, NUL-padded */
} kestrel_Health;

/* "kestrel.LinkHealth.v1" on <prefix>/mavlink/health; 184 bytes. */
typedef struct kestrel_LinkHealth {
    uint64_t stamp_ns;
    uint64_t seq;
    uint64_t sent;
    uint64_t odometry_sent;
    uint64_t dropped;
    uint64_t write_errors;
    uint64_t frames_received;
    uint64_t checksum_errors;
    uint64_t autopilot_losses;
    uint64_t poses_refused;
    int64_t time_offset_ns;
    uint64_t timesync_rtt_ns;
    uint32_t state; /* KESTREL_HEALTH_* */
    uint32_t time_base; /* KESTREL_TIME_BASE_* */
    uint32_t reset_counter;
    int32_t quality;
    uint32_t autopilot_system_id;
    uint32_t reserved;
    char link[KESTREL_HEALTH_SOURCE_LEN]; /* UTF-8, NUL-padded */
} kestrel_LinkHealth;

#define KESTREL_MAP_SAVE_PATH_LEN 512
#define KESTREL_MAP_SAVE_MESSAGE_LEN 240

/* "kestrel.MapSaveRequest.v1": request of <prefix>/map/save (request-response); 512 bytes. */
typedef struct kestrel_MapSaveRequest {
    char path[KESTREL_MAP_SAVE_PATH_LEN]; /* absolute, UTF-8, NUL-padded */
} kestrel_MapSaveRequest;

/* "kestrel.MapSaveResponse.v1": response of <prefix>/map/save; 256 bytes. */
typedef struct kestrel_MapSaveResponse {
    uint32_t ok;
    uint32_t reserved;
    uint64_t points;
    char message[KESTREL_MAP_SAVE_MESSAGE_LEN];
} kestrel_MapSaveResponse;

#ifdef __cplusplus
}
#endif

#endif /* KESTREL_TYPES_H */
