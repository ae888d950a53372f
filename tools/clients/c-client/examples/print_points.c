/*
 * A C consumer of kestrel's chunk topics: the world-frame points of each corrected motion
 * phase ("points"), the mapper's changed voxels ("map"), or the corrected trajectory
 * ("pose/corrected"), as a mapping or planning process would take them.
 *
 *   cargo build --release -p kestrel-client
 *   cc -O2 -I shared_types/include -I tools/clients/c-client/include tools/clients/c-client/examples/print_points.c \
 *      -L target/release -lkestrel_client -Wl,-rpath,"$PWD/target/release" -o print_points
 *   ./print_points [--prefix kestrel] [--topic points|map|pose/corrected] [--count N] [--csv]
 *
 * One line per chunk; --csv prints seq,elements,correction_epoch,x0,y0,z0,xn,yn,zn (the
 * first and last point or pose position). The element buffer starts small and grows when
 * kestrel_subscriber_take_chunk says a chunk needs more (-2). Ctrl-C ends it. Also valid C++.
 */
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "kestrel_client.h"

static volatile sig_atomic_t stop = 0;

static void on_signal(int sig) {
    (void)sig;
    stop = 1;
}

/* Position i of the chunk's elements, points or poses. */
static void position(int poses, const void *elements, size_t i, double out[3]) {
    if (poses) {
        const kestrel_Pose *p = (const kestrel_Pose *)elements + i;
        for (int k = 0; k < 3; k++) out[k] = p->position_m[k];
    } else {
        const kestrel_WorldPoint *p = (const kestrel_WorldPoint *)elements + i;
        for (int k = 0; k < 3; k++) out[k] = p->position_m[k];
    }
}

int main(int argc, char **argv) {
    const char *prefix = "kestrel";
    const char *topic = "points";
    unsigned long long count = 0, printed = 0;
    int csv = 0;
    for (int i = 1; i < argc; i++) {
        if (strcmp(argv[i], "--prefix") == 0 && i + 1 < argc) prefix = argv[++i];
        else if (strcmp(argv[i], "--topic") == 0 && i + 1 < argc) topic = argv[++i];
        else if (strcmp(argv[i], "--count") == 0 && i + 1 < argc) count = strtoull(argv[++i], NULL, 10);
        else if (strcmp(argv[i], "--csv") == 0) csv = 1;
        else {
            fprintf(stderr, "usage: %s [--prefix P] [--topic points|map|pose/corrected] [--count N] [--csv]\n", argv[0]);
            return 2;
        }
    }
    signal(SIGINT, on_signal);
    signal(SIGTERM, on_signal);

    kestrel_subscriber *sub = kestrel_subscriber_open(prefix, topic);
    if (sub == NULL) {
        fprintf(stderr, "print_points: %s\n", kestrel_last_error());
        return 1;
    }
    size_t header_size = kestrel_subscriber_header_size(sub);
    size_t element_size = kestrel_subscriber_element_size(sub);
    if (header_size == 0) {
        fprintf(stderr, "print_points: %s is not a chunk topic (use print_pose)\n", topic);
        kestrel_subscriber_close(sub);
        return 2;
    }
    int poses = header_size == sizeof(kestrel_PoseChunkHeader);
    union {
        kestrel_PoseChunkHeader poses;
        kestrel_PointChunkHeader points;
    } header;
    size_t capacity = 256;
    void *elements = malloc(capacity * element_size);
    int status = 0;
    while (!stop && elements != NULL && (count == 0 || printed < count)) {
        if (kestrel_subscriber_wait(sub, 200) < 0) {
            fprintf(stderr, "print_points: %s\n", kestrel_last_error());
            status = 1;
            break;
        }
        int got;
        size_t len = 0;
        while ((count == 0 || printed < count) &&
               (got = kestrel_subscriber_take_chunk(sub, &header, header_size, elements, capacity, &len)) != 0) {
            if (got == -2) { /* room for len elements, and the same chunk again */
                void *bigger = realloc(elements, len * element_size);
                if (bigger == NULL) {
                    fprintf(stderr, "print_points: no memory for %zu elements\n", len);
                    status = 1;
                    stop = 1;
                    break;
                }
                elements = bigger;
                capacity = len;
                continue;
            }
            if (got < 0) {
                fprintf(stderr, "print_points: %s\n", kestrel_last_error());
                status = 1;
                stop = 1;
                break;
            }
            unsigned long long seq = poses ? header.poses.seq : header.points.seq;
            unsigned epoch = poses ? header.poses.correction_epoch : header.points.correction_epoch;
            double first[3] = {0, 0, 0}, last[3] = {0, 0, 0};
            if (len > 0) {
                position(poses, elements, 0, first);
                position(poses, elements, len - 1, last);
            }
            if (csv) {
                printf("%llu,%zu,%u,%.9g,%.9g,%.9g,%.9g,%.9g,%.9g\n", seq, len, epoch, first[0], first[1], first[2], last[0],
                       last[1], last[2]);
            } else {
                printf("%s seq %llu: %zu %s, epoch %u, first [%+.3f %+.3f %+.3f] last [%+.3f %+.3f %+.3f] m\n", topic, seq, len,
                       poses ? "poses" : "points", epoch, first[0], first[1], first[2], last[0], last[1], last[2]);
            }
            fflush(stdout);
            printed++;
        }
    }
    fprintf(stderr, "%llu chunks printed; %llu missed\n", printed, (unsigned long long)kestrel_subscriber_missed(sub));
    free(elements);
    kestrel_subscriber_close(sub);
    return status;
}
