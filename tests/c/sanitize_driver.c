/*
 * Sanitizer driver: every public function of a generated model, fed hostile states.
 *
 * Built by tests/test_sanitize.py with -fsanitize=address,undefined (and the float checks),
 * -fno-sanitize-recover=all, so that any report aborts the run. Compiled with
 *   -DMG_HEADER="name.h" -DMG_PREFIX=name -DMG_NX=.. -DMG_NU=.. -DMG_NQ=.. -DMG_NY=..
 * It prints one line per controller call, "mode u[0] u[1] ...", for the test to check that
 * the output is finite and within the limits in every case. With -DMG_HAS_ESTIMATOR (and
 * -DMG_HIST=H) the estimator is fed hostile measurements and inputs too, and its latency
 * prediction hostile command histories of up to H ticks; the last two lines count the
 * estimate entries that were not finite, "estimator_nonfinite N", and the predicted entries
 * that were not finite from a finite start, "predict_nonfinite N".
 */
#include <float.h>
#include <math.h>
#include <stdio.h>

#include MG_HEADER

#define MG_CAT2(a, b) a##b
#define MG_CAT(a, b) MG_CAT2(a, b)
#define MG(name) MG_CAT(MG_PREFIX, MG_CAT(_, name))

typedef MG(real) real;

/* deterministic xorshift64* generator: the same cases in every run */
static unsigned long long rng_state = 0x9E3779B97F4A7C15ULL;

static double uniform(void)
{
    rng_state ^= rng_state >> 12;
    rng_state ^= rng_state << 25;
    rng_state ^= rng_state >> 27;
    return (double)((rng_state * 2685821657736338717ULL) >> 11) / 9007199254740992.0;
}

/* a double as the scalar type without undefined overflow: out of range becomes +-inf */
static real to_real(double v)
{
    if (sizeof(real) < sizeof(double) && v == v && fabs(v) > FLT_MAX) {
        return (real)(v > 0 ? INFINITY : -INFINITY);
    }
    return (real)v;
}

static const double SPECIAL[] = {
    0.0, -0.0, 1e-320, -4.9e-324, 1e-300, 1e-30, 1e-7, 1.0, -1.0, 3.141592653589793,
    1e3, -1e6, 1e15, 1e30, -1e30, 1e100, 1e300, -1e300, DBL_MAX, -DBL_MAX,
};
#define N_SPECIAL ((int)(sizeof SPECIAL / sizeof SPECIAL[0]))

/* case k: a state vector of a kind chosen by k */
static void make_state(int k, real x[])
{
    int i;
    int kind = k % 8;
    for (i = 0; i < MG_NX; ++i) {
        double v;
        switch (kind) {
        case 0: v = 2.0 * uniform() - 1.0; break;                           /* ordinary */
        case 1: v = (2.0 * uniform() - 1.0) * 1e3; break;                   /* large */
        case 2: v = SPECIAL[(int)(uniform() * N_SPECIAL) % N_SPECIAL]; break; /* special */
        case 3: v = (2.0 * uniform() - 1.0) * pow(10.0, 600.0 * uniform() - 300.0); break;
        case 4: v = (i == k % MG_NX) ? NAN : 2.0 * uniform() - 1.0; break;  /* one NaN */
        case 5: v = (i == k % MG_NX) ? INFINITY : 0.5; break;               /* one +inf */
        case 6: v = (i == k % MG_NX) ? -INFINITY : -0.5; break;             /* one -inf */
        default: v = SPECIAL[(k / 8 + i) % N_SPECIAL]; break;               /* sweep */
        }
        x[i] = to_real(v);
    }
}

int main(void)
{
    static const double times[] = {0.0, 1e-3, 5.0, 1e9, -1.0};
    MG(controller) c;
    real x[MG_NX], xdot[MG_NX], A[MG_NX * MG_NX], Bx[MG_NX * MG_NU];
    real M[MG_NQ * MG_NQ], h[MG_NQ], B[MG_NQ * MG_NU], y[MG_NY], u[MG_NU], uin[MG_NU];
    volatile real sink = 0;
    int k, j;

#ifdef MG_HAS_ESTIMATOR
    MG(estimator) est;
    real yin[MG_NY], xhat[MG_NX], xahead[MG_NX];
    real uhist[(MG_HIST + 1) * MG_NU];
    long est_nonfinite = 0, predict_nonfinite = 0;
#endif

    MG(controller_init)(&c);
    for (k = 0; k < 4000; ++k) {
        make_state(k, x);
        for (j = 0; j < MG_NU; ++j) {
            uin[j] = to_real(k % 3 == 0 ? SPECIAL[k % N_SPECIAL] : 2.0 * uniform() - 1.0);
        }
        MG(dynamics)(x, uin, xdot);
        MG(mass_matrix)(x, M);
        MG(bias)(x, h);
        MG(input_matrix)(x, B);
        MG(jacobian)(x, uin, A, Bx);
        MG(outputs)(x, uin, y);
        sink += MG(energy)(x) + xdot[0] + M[0] + h[0] + B[0] + A[0] + Bx[0] + y[0];
        {
            real xs[MG_NX];
            for (j = 0; j < MG_NX; ++j) {
                xs[j] = x[j];
            }
            MG(rk4_step)(xs, uin, to_real(1e-3));
            sink += xs[0];
        }
        /* the controller keeps state between calls: every 50 cases start afresh */
        if (k % 50 == 0) {
            MG(controller_init)(&c);
        }
        {
            int mode = MG(controller_step)(&c, x, to_real(times[k % 5]), u);
            printf("%d", mode);
            for (j = 0; j < MG_NU; ++j) {
                printf(" %.9g", (double)u[j]);
            }
            printf("\n");
        }
#ifdef MG_HAS_ESTIMATOR
        /* the estimator restarts from a hostile state every 50 cases, and is otherwise fed
         * hostile measurements (the outputs of the hostile state, or raw specials) */
        if (k % 50 == 0) {
            MG(estimator_init)(&est, x);
        }
        for (j = 0; j < MG_NY; ++j) {
            yin[j] = k % 2 ? y[j] : to_real(SPECIAL[(k + j) % N_SPECIAL]);
        }
        MG(estimator_step)(&est, yin, uin, xhat);
        for (j = 0; j < MG_NX; ++j) {
            est_nonfinite += !isfinite(xhat[j]);
        }
        /* latency compensation: the command history takes the hostile inputs, the prediction
         * starts from the estimate or, every third case, from the hostile state itself, over
         * 0..MG_HIST ticks; its result must stay finite */
        if (k == 0) {
            for (j = 0; j < (MG_HIST + 1) * MG_NU; ++j) {
                uhist[j] = to_real(0.0);
            }
        }
        MG(command_push)(uhist, MG_HIST, uin);
        MG(estimator_predict)(k % 3 ? xhat : x, uhist, k % (MG_HIST + 1), xahead);
        for (j = 0; j < MG_NX; ++j) {
            predict_nonfinite += (k % 3 ? 1 : isfinite(x[j])) && !isfinite(xahead[j]);
        }
#endif
    }
#ifdef MG_HAS_ESTIMATOR
    printf("estimator_nonfinite %ld\n", est_nonfinite);
    printf("predict_nonfinite %ld\n", predict_nonfinite);
#endif
    (void)sink;
    return 0;
}
