/*
 * kestrel_client.h: subscribe to kestrel's services from C or C++.
 *
 * Link with libkestrel_client.so (built by `cargo build --release -p kestrel-client`, in
 * target/release/); the payload structs are those of kestrel_types.h. The library opens
 * iceoryx2 ports with the settings the kestrel daemons use, so it attaches to a running
 * pipeline; samples are copied into your struct (a kestrel_Pose is 120 bytes).
 *
 *   kestrel_subscriber *sub = kestrel_subscriber_open("kestrel", "pose/live");
 *   if (!sub) { fprintf(stderr, "%s\n", kestrel_last_error()); return 1; }
 *   kestrel_Pose pose;
 *   for (;;) {
 *       if (kestrel_subscriber_wait(sub, 100) < 0) break;
 *       while (kestrel_subscriber_take(sub, &pose, sizeof pose) == 1) use(&pose);
 *   }
 *   kestrel_subscriber_close(sub);
 *
 * Fixed-size topics, read with kestrel_subscriber_take: "imu/raw" (kestrel_ImuSample),
 * "lidar/scan" (kestrel_LidarScan), "pose/live" (kestrel_Pose), "motion"
 * (kestrel_MotionEvent), "imu/health", "lidar/health", "bridge/health", "estimator/health",
 * "mapper/health" and "recorder/health" (kestrel_Health),
 * "mavlink/health" (kestrel_LinkHealth). A remote vehicle's topics (kestrel-bridge) are
 * "remote/<vehicle>/<topic>", e.g. "remote/v1/pose/live".
 * Chunk topics, a header plus a run of elements, read with kestrel_subscriber_take_chunk:
 * "pose/corrected" (kestrel_PoseChunkHeader + kestrel_Pose), "points" and "map"
 * (kestrel_PointChunkHeader + kestrel_WorldPoint).
 *
 * A handle belongs to one thread at a time; different handles may be used from different
 * threads. Errors never abort: functions return NULL or -1 and kestrel_last_error() says why.
 * The process must be a member of the group that owns iceoryx2's root directory (`kestrel`
 * on a vehicle, README "Who may subscribe"); otherwise kestrel_subscriber_open fails with a
 * message that says "permission denied" and names the group to join.
 * See tools/clients/c-client/examples/print_pose.c and print_points.c.
 */
#ifndef KESTREL_CLIENT_H
#define KESTREL_CLIENT_H

#include <stddef.h>
#include <stdint.h>

#include "kestrel_types.h"

#ifdef __cplusplus
extern "C" {
#endif

typedef struct KestrelSubscriber kestrel_subscriber;

/* Opens a subscriber on "<prefix>/<topic>" (prefix NULL: "kestrel"). The publisher need not
 * exist yet. NULL on failure. */
kestrel_subscriber *kestrel_subscriber_open(const char *prefix, const char *topic);

/* Bytes of one sample of the topic (sizeof(kestrel_Pose), ...); 0 for NULL. */
size_t kestrel_subscriber_payload_size(const kestrel_subscriber *sub);

/* Copies the oldest waiting sample into out, whose size must be the payload size:
 * 1 a sample was copied, 0 none is waiting, -1 error (also on a chunk topic). */
int kestrel_subscriber_take(kestrel_subscriber *sub, void *out, size_t out_size);

/* A chunk topic's header size (sizeof(kestrel_PoseChunkHeader), ...) and element size
 * (sizeof(kestrel_Pose), sizeof(kestrel_WorldPoint)); both 0 for a fixed-size topic. The
 * payload size of a chunk topic is 0. */
size_t kestrel_subscriber_header_size(const kestrel_subscriber *sub);
size_t kestrel_subscriber_element_size(const kestrel_subscriber *sub);

/* Copies the oldest waiting chunk: its header into header (header_size must be the header
 * size), its elements into elements (room for capacity of them; NULL if capacity is 0),
 * and their number into *len. 1 copied, 0 none is waiting, -1 error, -2 the chunk has more
 * than capacity elements: nothing is copied, *len says how many, and the same chunk comes
 * first again once you call with room for it. */
int kestrel_subscriber_take_chunk(kestrel_subscriber *sub, void *header, size_t header_size, void *elements,
                                  size_t capacity, size_t *len);

/* Sleeps until a sample (or chunk) may be waiting or timeout_ms passes: 1 woken (or a sample already
 * waits), 0 timed out or interrupted by a signal (check your stop flag), -1 error.
 * It sleeps on the topic's semaphore in shared memory (kestrel's fast event service, a futex), and
 * ends the sleep at the timeout with a POSIX timer that sends the calling thread the real-time
 * signal SIGRTMIN+5 every min(timeout, 5 ms) during the call; the library installs an empty
 * handler for that signal (without SA_RESTART). Leave SIGRTMIN+5 to it. */
int kestrel_subscriber_wait(kestrel_subscriber *sub, uint32_t timeout_ms);

/* Samples sent by the publishers that this subscriber never received (its seq gaps). */
uint64_t kestrel_subscriber_missed(const kestrel_subscriber *sub);

/* Closes the subscriber; NULL is allowed. */
void kestrel_subscriber_close(kestrel_subscriber *sub);

/* This thread's last error message, "" when none. Valid until its next failing call. */
const char *kestrel_last_error(void);

#ifdef __cplusplus
}
#endif

#endif /* KESTREL_CLIENT_H */
