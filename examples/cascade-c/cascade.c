/* A controller of the user's in C: the EMPS benchmark's cascade (a proportional position loop
 * around a proportional velocity loop, the velocity from a two-tap filter of the encoder, a
 * one-sample computation delay, +-10 V), joining the loop through libhil_node. In lockstep its
 * commands equal the built-in cascade's bit for bit: the same double arithmetic in the same
 * order (built with -ffp-contract=off, so that no multiply-add is fused). */

#include <stdio.h>

#include "hil_node.h"

static const double KP_1_S = 160.18;
static const double KV_V_S_M = 243.45;
static const double SATURATION_V = 10.0;

struct cascade {
    double dt_s;
    int started;
    double previous_position_m;
    double previous_filtered_m;
    double pending_v; /* computed at the last tick, applied at this one */
};

static double clamp(double v, double lo, double hi) {
    return v < lo ? lo : (v > hi ? hi : v);
}

/* Command k: the applied voltage, then what the loop records beside it. */
static void update(struct cascade *c, double position_m, double reference_m, double out[4]) {
    double previous = c->started ? c->previous_position_m : position_m;
    double filtered = 0.5 * position_m + 0.5 * previous;
    double previous_filtered = c->started ? c->previous_filtered_m : filtered;
    double velocity = (filtered - previous_filtered) / c->dt_s;
    double error = reference_m - position_m;
    double nu = KV_V_S_M * (KP_1_S * error - velocity);
    out[0] = clamp(c->pending_v, -SATURATION_V, SATURATION_V);
    out[1] = nu;
    out[2] = velocity;
    out[3] = error;
    c->pending_v = nu;
    c->started = 1;
    c->previous_position_m = position_m;
    c->previous_filtered_m = filtered;
}

static int failed(const char *what, HilStatus status) {
    fprintf(stderr, "cascade-c: %s: %s (%s)\n", what, hil_last_error(), hil_status_name(status));
    return 1;
}

int main(void) {
    HilNode *node = NULL;
    HilStatus status = hil_node_open_env(&node);
    if (status != HIL_STATUS_OK) return failed("opening the loop", status);
    int64_t position = hil_node_signal_index(node, HIL_STREAM_SENSOR, "position_m");
    int64_t wanted = hil_node_signal_index(node, HIL_STREAM_REFERENCE, "position_m");
    if (position < 0 || wanted < 0 || hil_node_signal_count(node, HIL_STREAM_COMMAND) != 4) {
        fprintf(stderr, "cascade-c: the loop has no position_m to control, or wants another command\n");
        hil_node_close(node);
        return 1;
    }
    struct cascade c = {.dt_s = hil_node_dt_s(node)};
    HilTick tick;
    while ((status = hil_node_next(node, &tick)) == HIL_STATUS_OK) {
        double command[4];
        update(&c, tick.sensor[position], tick.reference[wanted], command);
        status = hil_node_send(node, tick.k, command, 4);
        if (status != HIL_STATUS_OK) break;
    }
    if (status != HIL_STATUS_END) {
        failed("the loop", status);
        hil_node_close(node);
        return 1;
    }
    status = hil_node_close(node);
    return status == HIL_STATUS_OK ? 0 : failed("closing", status);
}
