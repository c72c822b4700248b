/* A plant model of the user's in C: the EMPS axis (a DC motor and ball screw moving a carriage,
 * seen from the load side), M q'' = g u - Fv q' - Fc sign(q') - offset, solved exactly between
 * ticks as the drive force is constant over one, with stiction at zero speed, and read by an
 * incremental encoder. It stands in the plant's place through libhil_node and is the loop's
 * clock master: the loop calls measure for sensor k, then advance with command k over
 * [t_k, t_k+1). Its parameters are the rig's (hil_node_rig_parameter). In lockstep the loop
 * equals the built-in EMPS plant's bit for bit: the same double arithmetic in the same order
 * (built with -ffp-contract=off), and the C library's exp, expm1, log and round. */

#include <math.h>
#include <stdio.h>

#include "hil_node.h"

struct emps {
    double mass, viscous, coulomb, offset, gain, encoder_step, dt;
    double q, v;
    int64_t disturbance, load; /* reference signals fed into the model, -1 when absent */
};

static int measure(void *user, uint64_t tick, double *sensor, size_t len) {
    (void)tick;
    const struct emps *p = user;
    if (len != 1) return 1;
    sensor[0] = p->encoder_step > 0.0 ? round(p->q / p->encoder_step) * p->encoder_step : p->q;
    return 0;
}

/* The state after dt under the constant drive command u [V]. */
static void step(struct emps *p, double u) {
    double drive = p->gain * u - p->offset;
    double q = p->q, v = p->v, remaining = p->dt;
    /* Each pass ends at the step's end or at a reversal of the velocity. */
    for (int pass = 0; pass < 4 && remaining > 0.0; pass++) {
        double direction;
        if (v != 0.0) {
            direction = v > 0.0 ? 1.0 : -1.0;
        } else if (fabs(drive) > p->coulomb) {
            direction = drive > 0.0 ? 1.0 : -1.0;
        } else {
            break; /* stuck: static friction balances the drive */
        }
        double force = drive - p->coulomb * direction;
        double a = force / p->mass;
        double lambda = p->viscous / p->mass;
        int stopping = 0;
        double t = remaining;
        if (v != 0.0 && force * direction < 0.0) {
            double stop = lambda == 0.0 ? -v / a : log((v - a / lambda) / -(a / lambda)) / lambda;
            if (stop < remaining) {
                stopping = 1;
                t = stop;
            }
        }
        double dq, v_end;
        if (lambda == 0.0) {
            dq = v * t + 0.5 * a * t * t;
            v_end = v + a * t;
        } else {
            double v_inf = a / lambda;
            double integral = -expm1(-lambda * t) / lambda;
            double decay = exp(-lambda * t);
            dq = v_inf * t + (v - v_inf) * integral;
            v_end = v_inf + (v - v_inf) * decay;
        }
        q += dq;
        if (stopping) {
            v = 0.0;
            remaining -= t;
        } else {
            v = v_end;
            remaining = 0.0;
        }
    }
    p->q = q;
    p->v = v;
}

static int advance(void *user, uint64_t tick, const double *command, size_t command_len,
                   const double *reference, size_t reference_len) {
    (void)tick;
    (void)reference_len;
    struct emps *p = user;
    if (command_len < 1) return 1;
    double disturbance = p->disturbance >= 0 ? reference[p->disturbance] : 0.0;
    double load = p->load >= 0 ? reference[p->load] : 0.0;
    double u = command[0] + disturbance;
    /* The constant force offset and the load act inside the drive force. */
    step(p, u + load / p->gain);
    return 0;
}

static int failed(const char *what, HilStatus status) {
    fprintf(stderr, "emps-plant: %s: %s (%s)\n", what, hil_last_error(), hil_status_name(status));
    return 1;
}

int main(void) {
    HilNode *node = NULL;
    HilStatus status = hil_plant_open_env(&node);
    if (status != HIL_STATUS_OK) return failed("opening the loop", status);
    struct emps p = {.dt = hil_node_dt_s(node), .v = 0.0};
    struct { const char *key; double *into; } wanted[] = {
        {"mass_kg", &p.mass},
        {"viscous_n_s_m", &p.viscous},
        {"coulomb_n", &p.coulomb},
        {"offset_n", &p.offset},
        {"drive_gain_n_v", &p.gain},
        {"encoder_step_m", &p.encoder_step},
        {"initial_position_m", &p.q},
    };
    for (size_t i = 0; i < sizeof wanted / sizeof wanted[0]; i++) {
        status = hil_node_rig_parameter(node, wanted[i].key, wanted[i].into);
        if (status != HIL_STATUS_OK) {
            failed("this model is the EMPS axis", status);
            hil_node_close(node);
            return 1;
        }
    }
    /* The rig's file leaves out what it does not have: an input delay, effects. */
    double delay = 0.0;
    hil_node_rig_parameter(node, "input_delay_samples", &delay);
    size_t effects = hil_node_rig_parameter_count(node, "effects.");
    if (delay != 0.0 || effects > 0 || hil_node_signal_count(node, HIL_STREAM_SENSOR) != 1) {
        fprintf(stderr, "emps-plant: this model has no input delay, no effects and one sensor signal\n");
        hil_node_close(node);
        return 1;
    }
    p.disturbance = hil_node_signal_index(node, HIL_STREAM_REFERENCE, "input_disturbance_v");
    p.load = hil_node_signal_index(node, HIL_STREAM_REFERENCE, "load_force_n");
    HilPlantModel model = {.user = &p, .measure = measure, .advance = advance};
    status = hil_plant_run(node, &model);
    if (status != HIL_STATUS_OK) {
        failed("the loop", status);
        hil_node_close(node);
        return 1;
    }
    status = hil_node_close(node);
    return status == HIL_STATUS_OK ? 0 : failed("closing", status);
}
