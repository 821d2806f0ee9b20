/* The embedded use case: drive a generated closed-loop kernel from C alone and compare with
 * reference values computed in Python by sim.stick_slip (tests/test_compiled_kernel.py).
 *
 * Build: cc -std=c99 -O2 -ffp-contract=off -Wall -Wextra -Werror -I generated
 *        tests/c/test_closed_loop.c generated/sipc_lqr_closed_loop.c -lm
 * Run:   ./a.out REFERENCE_FILE
 * Each non-comment line of REFERENCE_FILE:
 *   friction method rtol atol h t_final X0 theta0 Xdot0 thetadot0 status t_end X theta Xdot
 *   thetadot tol
 * For each line the kernel runs twice: once with sipc_lqr_closed_loop_simulate, once as an
 * embedded loop (init, then step(1 ms) until t_final or a status); both must end with the
 * given status, t_end and state within tol. Exit status: the number of failures.
 *
 * Run:   ./a.out --hostile
 * Hostile inputs (no reference file): states beyond the bound or not finite, tolerances and
 * output steps outside their ranges, a state where linearize overflows; each must give its
 * documented status, never undefined behaviour (tests/test_compiled_kernel.py builds this
 * with -Wconversion -Werror and, where the compiler has them, ASan and UBSan). */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "sipc_lqr_closed_loop.h"

#define NY SIPC_LQR_CLOSED_LOOP_NY

static const double PLANT[4] = {0.815, 0.21, 0.305, 9.81};
/* Table 2: Fc, Fs, vs, Fv, sigma0, sigma1; Karnopp's band dv */
static const double TABLE2[SIPC_LQR_CLOSED_LOOP_N_FP] = {0.431, 0.844, 0.105, 3.0, 121.0, 70.0,
                                                         1e-4};
static const int LUGRE[1] = {SIPC_LQR_CLOSED_LOOP_FRICTION_LUGRE};
static const int FORWARD[1] = {SIPC_LQR_CLOSED_LOOP_FORWARD};

#define K(name) SIPC_LQR_CLOSED_LOOP_##name

static int expect(const char *what, int got, int want)
{
    printf("hostile %-40s status %d (want %d): %s\n", what, got, want, got == want ? "ok" : "FAIL");
    return got != want;
}

/* One whole run with out_step and bound; the status (t_end, y_end and n_out to the caller). */
static int run(const double *y0, double t_final, double rtol, double atol, double bound,
               double out_step, double *t_end, double *y_end, int *n_out)
{
    static double t[64], x[64 * NY], u[64], F[64];
    return sipc_lqr_closed_loop_simulate(y0, PLANT, LUGRE, TABLE2, NULL, 0, 0.0, NULL, t_final,
                                         K(DOPRI5), rtol, atol, 0.0, bound, out_step, t, x, u,
                                         F, NULL, 64, n_out, t_end, y_end, NULL);
}

static int hostile(void)
{
    int failures = 0, n_out = 0;
    double t_end = -1.0, y_end[NY];
    const double far[NY] = {1e300, 0.1, 0.0, 0.0, 0.0}, start[NY] = {0.0, 0.3, 0.0, 0.0, 0.0};
    const double nan_y[NY] = {0.0, NAN, 0.0, 0.0, 0.0};
    const double spinning[NY] = {0.0, 0.1, 0.0, 1e200, 0.0}; /* thetadot^2 overflows */
    failures += expect("x0 = 1e300: diverged at t = 0",
                       run(far, 1.0, 1e-8, 1e-10, K(BOUND), 0.01, &t_end, y_end, &n_out),
                       K(DIVERGED));
    failures += t_end != 0.0 || n_out != 1;
    failures += expect("theta0 = NaN", run(nan_y, 1.0, 1e-8, 1e-10, K(BOUND), 0.01, &t_end,
                                           y_end, &n_out), K(BAD_INPUT));
    failures += expect("out_step = 1e-300 (grid index overflows a long)",
                       run(start, 30.0, 1e-8, 1e-10, K(BOUND), 1e-300, &t_end, y_end, &n_out),
                       K(BAD_INPUT));
    failures += expect("t_final = 1e300, out_step = 1",
                       run(start, 1e300, 1e-8, 1e-10, K(BOUND), 1.0, &t_end, y_end, &n_out),
                       K(BAD_INPUT));
    failures += expect("atol = 1e300", run(start, 1.0, 1e-8, 1e300, K(BOUND), 0.01, &t_end,
                                           y_end, &n_out), K(BAD_INPUT));
    failures += expect("rtol = 1e-300", run(start, 1.0, 1e-300, 1e-10, K(BOUND), 0.01, &t_end,
                                            y_end, &n_out), K(BAD_INPUT));
    failures += expect("bound = NaN", run(start, 1.0, 1e-8, 1e-10, NAN, 0.01, &t_end, y_end,
                                          &n_out), K(BAD_INPUT));
    failures += expect("bound = 0.2 below theta0 = 0.3: diverged at t = 0",
                       run(start, 1.0, 1e-8, 1e-10, 0.2, 0.01, &t_end, y_end, &n_out),
                       K(DIVERGED));
    failures += t_end != 0.0;
    failures += expect("bound = 0.5: diverged on the way",
                       run(start, 30.0, 1e-8, 1e-10, 0.5, 0.01, &t_end, y_end, &n_out),
                       K(DIVERGED));
    for (int i = 0; i < NY; ++i) failures += !(fabs(y_end[i]) <= 0.5);
    failures += expect("bound = INFINITY", run(start, 1.0, 1e-8, 1e-10, INFINITY, 0.01, &t_end,
                                               y_end, &n_out), K(OK));
    double ydot[NY], J[NY * NY];
    failures += expect("linearize at thetadot = 1e200",
                       sipc_lqr_closed_loop_linearize(spinning, PLANT, LUGRE, TABLE2, 0.0,
                                                      FORWARD, 0.0, 0, ydot, J),
                       K(NOT_FINITE));
    failures += expect("linearize at theta = 0.3",
                       sipc_lqr_closed_loop_linearize(start, PLANT, LUGRE, TABLE2, 0.0,
                                                      FORWARD, 0.0, 0, ydot, J),
                       K(OK));
    sipc_lqr_closed_loop_t s;
    failures += expect("init at x0 = 1e300",
                       sipc_lqr_closed_loop_init(&s, far, PLANT, LUGRE, TABLE2, NULL, 0, 0.0,
                                                 NULL, K(DOPRI5), 1e-8, 1e-10, 0.0),
                       K(DIVERGED));
    failures += expect("step after it", sipc_lqr_closed_loop_step(&s, 1e-3), K(DIVERGED));
    printf("hostile: %d failures\n", failures);
    return failures;
}

static int compare(const char *what, int line, int status, double t_end, const double *y,
                   int want_status, double want_t, const double *want_y, double tol)
{
    double worst = fabs(t_end - want_t);
    for (int i = 0; i < 4; ++i)
        if (fabs(y[i] - want_y[i]) > worst) worst = fabs(y[i] - want_y[i]);
    const int ok = status == want_status && worst <= tol;
    printf("line %d %-9s status %d (want %d) t_end %.12g (want %.12g) max error %.3g: %s\n",
           line, what, status, want_status, t_end, want_t, worst, ok ? "ok" : "FAIL");
    return !ok;
}

int main(int argc, char **argv)
{
    if (argc != 2) {
        fprintf(stderr, "usage: %s REFERENCE_FILE | --hostile\n", argv[0]);
        return 100;
    }
    if (strcmp(argv[1], "--hostile") == 0) return hostile();
    FILE *f = fopen(argv[1], "r");
    if (!f) {
        fprintf(stderr, "cannot open %s\n", argv[1]);
        return 100;
    }
    char buf[1024];
    int failures = 0, line = 0, cases = 0;
    while (fgets(buf, sizeof buf, f)) {
        ++line;
        if (buf[0] == '#' || buf[0] == '\n') continue;
        int friction, method, want_status;
        double rtol, atol, h, t_final, y0[NY] = {0}, want_t, want_y[4], tol;
        int n = sscanf(buf, "%d %d %lf %lf %lf %lf %lf %lf %lf %lf %d %lf %lf %lf %lf %lf %lf",
                       &friction, &method, &rtol, &atol, &h, &t_final, &y0[0], &y0[1], &y0[2],
                       &y0[3], &want_status, &want_t, &want_y[0], &want_y[1], &want_y[2],
                       &want_y[3], &tol);
        if (n != 17) {
            fprintf(stderr, "line %d: expected 17 fields, got %d\n", line, n);
            fclose(f);
            return 100;
        }
        ++cases;
        /* whole run */
        double t_end, y_end[NY];
        long counts[SIPC_LQR_CLOSED_LOOP_N_COUNTS];
        int n_out;
        const int model[1] = {friction};
        int status = sipc_lqr_closed_loop_simulate(
            y0, PLANT, model, TABLE2, NULL, 0, 0.0, NULL, t_final, method, rtol, atol, h,
            SIPC_LQR_CLOSED_LOOP_BOUND, 0.0, NULL, NULL, NULL, NULL, NULL, 0, &n_out, &t_end,
            y_end, counts);
        failures += compare("simulate", line, status, t_end, y_end, want_status, want_t,
                            want_y, tol);
        /* embedded loop: one call per 1 ms control period */
        sipc_lqr_closed_loop_t s;
        status = sipc_lqr_closed_loop_init(&s, y0, PLANT, model, TABLE2, NULL, 0, 0.0, NULL,
                                           method, rtol, atol, h);
        const long periods = (long)floor(t_final / 1e-3 + 0.5);
        for (long k = 0; k < periods && status == SIPC_LQR_CLOSED_LOOP_OK; ++k)
            status = sipc_lqr_closed_loop_step(&s, t_final * (double)(k + 1) / (double)periods - s.t);
        failures += compare("embedded", line, status, s.t, s.y, want_status, want_t, want_y, tol);
    }
    fclose(f);
    if (cases == 0) {
        fprintf(stderr, "no cases in %s\n", argv[1]);
        return 100;
    }
    printf("%d cases, %d failures\n", cases, failures);
    return failures;
}
