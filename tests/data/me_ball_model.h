/*
 * The bouncing ball's model, shared by its FMI 2.0 entry points (me_ball_fmu.c) and its FMI 3.0
 * ones (me_ball_fmu3.c): the test fixture of the master's Model Exchange stepping
 * (orchestrator/core/model_exchange.py), independent of our plant and of our native layer, with
 * answers known in closed form (tests/me_ball_fixture.py).
 *
 *   der(h) = v,  der(v) = -g + a_in          (h in m, v in m/s, g and a_in in m/s^2)
 *
 * Three kinds of event, each counted in an output so that a test sees it was handled:
 *   - state event: the indicator h/h_nominal crosses zero downwards -> v := -e v (bounces);
 *   - time event at t_kick (s, if > 0), announced as the next event time -> v := v + dv (kicks);
 *   - step event: the completed-integrator-step call asks for Event Mode at the first completed
 *     step at or after t_step_event (s, if > 0) -> step_events := step_events + 1.
 * A NaN or infinite a_in is refused with a log line naming it; from t_fail (s, if > 0) on, the
 * derivatives are refused (an FMU failing inside the host's solver).
 * Value references: see me_ball_modelDescription.xml (the same numbers as VR_* below).
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

enum { VR_H, VR_DER_H, VR_V, VR_DER_V, VR_G, VR_E, VR_A_IN, VR_T_KICK, VR_DV, VR_BOUNCES, VR_T_STEP_EVENT,
       VR_STEP_EVENTS, VR_KICKS, VR_Z, VR_T_FAIL, VR_COUNT };

#define H_NOMINAL 1.0 /* m: scales the event indicator to about one */
#define TIME_EPS 1e-12 /* s: a time event is due at t >= t_kick - TIME_EPS */

typedef struct {
    double r[VR_COUNT];
    double time;
    int kicked, step_event_done, step_event_pending;
    char name[128];
    char message[160]; /* the last refusal, for the entry points' logger */
} Ball;

static void ball_defaults(Ball* b)
{
    memset(b->r, 0, sizeof b->r);
    b->r[VR_H] = 1.0;
    b->r[VR_G] = 9.81;
    b->r[VR_E] = 0.7;
    b->time = 0.0;
    b->kicked = b->step_event_done = b->step_event_pending = 0;
}

static void ball_derivatives(const Ball* b, double dx[2])
{
    dx[0] = b->r[VR_V];
    dx[1] = -b->r[VR_G] + b->r[VR_A_IN];
}

/* 0, or -1 with b->message set once the derivatives are refused (from t_fail on) */
static int ball_refuses_derivatives(Ball* b)
{
    if (b->r[VR_T_FAIL] > 0.0 && b->time >= b->r[VR_T_FAIL]) {
        snprintf(b->message, sizeof b->message, "derivatives refused at t = %.9g s (t_fail)", b->time);
        return -1;
    }
    return 0;
}

static double ball_indicator(const Ball* b) { return b->r[VR_H] / H_NOMINAL; }

/* 0 on success; -1 with b->message set for a bad reference or value */
static int ball_get(Ball* b, unsigned vr, double* value)
{
    double dx[2];
    if (vr >= VR_COUNT) {
        snprintf(b->message, sizeof b->message, "no variable has value reference %u", vr);
        return -1;
    }
    ball_derivatives(b, dx);
    b->r[VR_DER_H] = dx[0];
    b->r[VR_DER_V] = dx[1];
    b->r[VR_Z] = ball_indicator(b);
    *value = b->r[vr];
    return 0;
}

static int ball_set(Ball* b, unsigned vr, double value)
{
    if (vr >= VR_COUNT) {
        snprintf(b->message, sizeof b->message, "no variable has value reference %u", vr);
        return -1;
    }
    if (vr == VR_A_IN && !isfinite(value)) {
        snprintf(b->message, sizeof b->message, "a_in = %g m/s2 is not a finite number", value);
        return -1;
    }
    b->r[vr] = value;
    return 0;
}

/* The event iteration's one pass: what changed, and the next time event if any. */
static void ball_event_update(Ball* b, int* values_changed, int* next_defined, double* next_time)
{
    *values_changed = 0;
    if (b->r[VR_H] <= 0.0 && b->r[VR_V] < 0.0) {
        b->r[VR_H] = 0.0;
        b->r[VR_V] = -b->r[VR_E] * b->r[VR_V];
        b->r[VR_BOUNCES] += 1.0;
        *values_changed = 1;
    }
    if (b->r[VR_T_KICK] > 0.0 && !b->kicked && b->time >= b->r[VR_T_KICK] - TIME_EPS) {
        b->r[VR_V] += b->r[VR_DV];
        b->r[VR_KICKS] += 1.0;
        b->kicked = 1;
        *values_changed = 1;
    }
    if (b->step_event_pending) {
        b->r[VR_STEP_EVENTS] += 1.0;
        b->step_event_pending = 0;
        b->step_event_done = 1;
    }
    *next_defined = b->r[VR_T_KICK] > 0.0 && !b->kicked;
    *next_time = *next_defined ? b->r[VR_T_KICK] : 0.0;
}

/* After a completed integrator step: 1 if the ball asks for Event Mode (the step event). */
static int ball_completed_step(Ball* b)
{
    if (b->r[VR_T_STEP_EVENT] > 0.0 && !b->step_event_done && !b->step_event_pending
        && b->time >= b->r[VR_T_STEP_EVENT]) {
        b->step_event_pending = 1;
        return 1;
    }
    return 0;
}

static void ball_set_states(Ball* b, const double x[2])
{
    b->r[VR_H] = x[0];
    b->r[VR_V] = x[1];
}

static void ball_get_states(const Ball* b, double x[2])
{
    x[0] = b->r[VR_H];
    x[1] = b->r[VR_V];
}
