/* A program a user writes against the exported controller library (hexalign export --format c):
 * it runs the controller over a recorded run and times each step.
 *
 *   cc -O2 -std=c99 -DHX_HEADER='"ms17_657_controller.h"' -DHX_PREFIX=ms17_657 -I OUT \
 *      examples/controller_driver.c OUT/ms17_657_controller.c OUT/hx_controller_map.c -lm -o driver
 *   ./driver inputs.bin outputs.bin
 *
 * inputs.bin: int32 samples, 6 float64 (the secondary's start pose, m and rad), then samples rows of
 * HX_NIN float64 (the map's inputs of each sample, laid out as the header's HX_IN_* macros say).
 * outputs.bin: samples rows of HX_NOUT float64. Prints the median and the largest step time, ns. */
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include HX_HEADER

#define HX_CAT2(a, b) a##b
#define HX_CAT(a, b) HX_CAT2(a, b)
#define HX_CONTROLLER HX_CAT(HX_PREFIX, _controller)
#define HX_INIT HX_CAT(HX_PREFIX, _init)
#define HX_STEP HX_CAT(HX_PREFIX, _step)

static int by_value(const void *a, const void *b) {
    double x = *(const double *) a, y = *(const double *) b;
    return (x > y) - (x < y);
}

int main(int argc, char **argv) {
    FILE *f;
    int samples, k;
    double start[6], *in, *out, *times;
    static HX_CONTROLLER controller;
    struct timespec t0, t1;
    if (argc != 3) { fprintf(stderr, "usage: %s inputs.bin outputs.bin\n", argv[0]); return 2; }
    f = fopen(argv[1], "rb");
    if (!f || fread(&samples, sizeof(int), 1, f) != 1 || fread(start, sizeof(double), 6, f) != 6 || samples <= 0) {
        fprintf(stderr, "%s: not an inputs file\n", argv[1]);
        return 2;
    }
    in = malloc((size_t) samples * HX_NIN * sizeof(double));
    out = malloc((size_t) samples * HX_NOUT * sizeof(double));
    times = malloc((size_t) samples * sizeof(double));
    if (!in || !out || !times || fread(in, sizeof(double), (size_t) samples * HX_NIN, f) != (size_t) samples * HX_NIN) {
        fprintf(stderr, "%s: cut short\n", argv[1]);
        return 2;
    }
    fclose(f);
    HX_INIT(&controller, start);
    for (k = 0; k < samples; ++k) {
        clock_gettime(CLOCK_MONOTONIC, &t0);
        if (HX_STEP(&controller, in + (long) k * HX_NIN, out + (long) k * HX_NOUT)) {
            fprintf(stderr, "step %d failed\n", k);
            return 1;
        }
        clock_gettime(CLOCK_MONOTONIC, &t1);
        times[k] = (t1.tv_sec - t0.tv_sec) * 1e9 + (t1.tv_nsec - t0.tv_nsec);
    }
    f = fopen(argv[2], "wb");
    if (!f || fwrite(out, sizeof(double), (size_t) samples * HX_NOUT, f) != (size_t) samples * HX_NOUT) {
        fprintf(stderr, "%s: cannot write\n", argv[2]);
        return 2;
    }
    fclose(f);
    qsort(times, (size_t) samples, sizeof(double), by_value);
    printf("median_step_ns %.0f max_step_ns %.0f\n", times[samples / 2], times[samples - 1]);
    free(in); free(out); free(times);
    return 0;
}
