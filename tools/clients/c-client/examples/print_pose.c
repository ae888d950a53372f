/*
 * A C consumer of kestrel's live pose, as a controller would follow the vehicle.
 *
 *   cargo build --release -p kestrel-client
 *   cc -O2 -I shared_types/include -I tools/clients/c-client/include tools/clients/c-client/examples/print_pose.c \
 *      -L target/release -lkestrel_client -Wl,-rpath,"$PWD/target/release" -o print_pose
 *   ./print_pose [--prefix kestrel] [--count N] [--csv]
 *
 * Prints each pose with its latency (IMU sample stamp to this print, CLOCK_MONOTONIC);
 * --csv prints seq,imu_seq,stamp_ns,x,y,z,qw,qx,qy,qz,state. Ctrl-C ends it. Also valid C++.
 */
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "kestrel_client.h"

static volatile sig_atomic_t stop = 0;

static void on_signal(int sig) {
    (void)sig;
    stop = 1;
}

static uint64_t monotonic_ns(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (uint64_t)ts.tv_sec * 1000000000u + (uint64_t)ts.tv_nsec;
}

static const char *state_name(uint32_t s) {
    switch (s) {
    case KESTREL_MOTION_INITIALISING: return "initialising";
    case KESTREL_MOTION_MOVING: return "moving";
    case KESTREL_MOTION_STANDSTILL: return "standstill";
    case KESTREL_MOTION_DEGRADED: return "degraded";
    default: return "unknown";
    }
}

int main(int argc, char **argv) {
    const char *prefix = "kestrel";
    unsigned long long count = 0, printed = 0;
    int csv = 0;
    for (int i = 1; i < argc; i++) {
        if (strcmp(argv[i], "--prefix") == 0 && i + 1 < argc) prefix = argv[++i];
        else if (strcmp(argv[i], "--count") == 0 && i + 1 < argc) count = strtoull(argv[++i], NULL, 10);
        else if (strcmp(argv[i], "--csv") == 0) csv = 1;
        else {
            fprintf(stderr, "usage: %s [--prefix P] [--count N] [--csv]\n", argv[0]);
            return 2;
        }
    }
    signal(SIGINT, on_signal);
    signal(SIGTERM, on_signal);

    kestrel_subscriber *sub = kestrel_subscriber_open(prefix, "pose/live");
    if (sub == NULL) {
        fprintf(stderr, "print_pose: %s\n", kestrel_last_error());
        return 1;
    }
    kestrel_Pose p;
    while (!stop && (count == 0 || printed < count)) {
        if (kestrel_subscriber_wait(sub, 200) < 0) {
            fprintf(stderr, "print_pose: %s\n", kestrel_last_error());
            break;
        }
        int got = 0;
        while ((count == 0 || printed < count) && (got = kestrel_subscriber_take(sub, &p, sizeof p)) == 1) {
            if (csv) {
                printf("%llu,%llu,%llu,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%u\n", (unsigned long long)p.seq,
                       (unsigned long long)p.imu_seq, (unsigned long long)p.stamp_ns, p.position_m[0], p.position_m[1],
                       p.position_m[2], p.world_from_body[0], p.world_from_body[1], p.world_from_body[2],
                       p.world_from_body[3], p.motion_state);
            } else {
                double latency_us = (double)(monotonic_ns() - p.stamp_ns) / 1e3;
                printf("seq %llu imu_seq %llu pos [%+.3f %+.3f %+.3f] m q [%+.4f %+.4f %+.4f %+.4f] %s epoch %u latency %.0f us\n",
                       (unsigned long long)p.seq, (unsigned long long)p.imu_seq, p.position_m[0], p.position_m[1],
                       p.position_m[2], p.world_from_body[0], p.world_from_body[1], p.world_from_body[2],
                       p.world_from_body[3], state_name(p.motion_state), p.correction_epoch, latency_us);
            }
            fflush(stdout);
            printed++;
        }
        if (got < 0) {
            fprintf(stderr, "print_pose: %s\n", kestrel_last_error());
            break;
        }
    }
    fprintf(stderr, "%llu poses printed; %llu missed\n", printed, (unsigned long long)kestrel_subscriber_missed(sub));
    kestrel_subscriber_close(sub);
    return 0;
}
