/* compensators.h: the friction compensators of `sim compensate`, one table (COMPENSATORS).
 *
 * Part of kernel.c's translation unit; the loop calls it only in a kernel built with
 * KERNEL_COMPENSATED (sim/compiled.py builds that variant on demand). Each
 * compensator of sim/compensators/ once in C, with the hook of sim/simulate.py:
 *   measurement(t, x, w) -> the state the controller sees,
 *   force(t, x, w)       -> added to the controller's command on input `input`,
 *   derivative(t, x, w, u, nominal) -> w', u the controller's command, nominal the
 *     constants of the nominal plant its block holds (nominal_at; kernel_init fills them);
 * w its states (y[NX + NK ..]), t the clock state. Its parameters are a caller's block
 * cp[0 .. n_cp) (kernel_init's compensator_p), laid out as each one's comment says; every
 * block starts with the compensator's code, the input its force acts on and the state it
 * measures (a position, or a velocity). tests/test_compiled_kernel.py runs each against its
 * Python class.
 */

/* the block's common head */
#define CP_CODE 0
#define CP_INPUT 1
#define CP_STATE 2
#define CP_HEAD 3

/* X_ref(t): the recorded frictionless reference, np.interp on nodes (t_k, X_k) (binary search;
 * constant outside them). */
static double reference_at(const double *tk, const double *xk, int n, double t)
{
    if (t <= tk[0]) return xk[0];
    if (t >= tk[n - 1]) return xk[n - 1];
    int lo = 0, hi = n - 1;
    while (hi - lo > 1) {
        const int mid = lo + (hi - lo) / 2;
        if (tk[mid] <= t) lo = mid; else hi = mid;
    }
    const double slope = (xk[hi] - xk[lo]) / (tk[hi] - tk[lo]);
    return xk[lo] + slope * (t - tk[lo]);
}

/* ---------------------------------------------------------- ANC (section 4, sim/compensators/anc.py) */

/* ANC blocks: head, gamma, n_f, n_ref, then f (n_f, Hz), [anc-force: |G_i| (n_f), arg G_i
 * (n_f)], t_ref (n_ref), X_ref (n_ref); anc-signal adds feed_controller after n_ref.
 * States theta_hat = [a1, b1, a2, b2, ...] (2 n_f). */
#define ANC_GAMMA (CP_HEAD + 0)
#define ANC_NF (CP_HEAD + 1)
#define ANC_NREF (CP_HEAD + 2)
#define ANC_FEED (CP_HEAD + 3) /* anc-signal only */

/* theta' psi(t), psi = [sin w1 t, cos w1 t, ...] (eq. (24)); psi to out if not NULL */
static double anc_estimate(const double *f, int nf, double t, const double *w, double *psi)
{
    double sum = 0.0;
    for (int i = 0; i < nf; ++i) {
        const double ph = 6.283185307179586 * f[i] * t, sn = sin(ph), cs = cos(ph);
        sum += w[2 * i] * sn + w[2 * i + 1] * cs;
        if (psi) {
            psi[2 * i] = sn;
            psi[2 * i + 1] = cs;
        }
    }
    return sum;
}

/* Normalized gradient law, eq. (26): theta' = Gamma eps psi, eps = (z - theta' psi) / m^2,
 * m^2 = 1 + psi' psi. */
static void normalized_gradient(double gamma, double z, const double *w, const double *psi,
                                int n, double *dw)
{
    double est = 0.0, m2 = 1.0;
    for (int i = 0; i < n; ++i) {
        est += w[i] * psi[i];
        m2 += psi[i] * psi[i];
    }
    const double eps = (z - est) / m2;
    for (int i = 0; i < n; ++i) dw[i] = gamma * eps * psi[i];
}

static int anc_signal_states(const double *cp) { return 2 * (int)cp[ANC_NF]; }

/* anc-signal: SNS = -theta' psi added to the measured position the controller sees */
static void anc_signal_measurement(const double *cp, double t, const double *x, const double *w,
                                   double *seen)
{
    memcpy(seen, x, sizeof(double) * NX);
    if (cp[ANC_FEED] != 0.0)
        seen[(int)cp[CP_STATE]] -= anc_estimate(cp + CP_HEAD + 4, (int)cp[ANC_NF], t, w, NULL);
}

static double anc_signal_force(const double *cp, double t, const double *x, const double *w)
{
    (void)cp, (void)t, (void)x, (void)w;
    return 0.0;
}

static void anc_signal_derivative(const double *cp, double t, const double *x, const double *w,
                                  const double *u, const kernel_constants_t *nominal, double *dw)
{
    (void)nominal;
    const int nf = (int)cp[ANC_NF], nref = (int)cp[ANC_NREF];
    const double *f = cp + CP_HEAD + 4, *tk = f + nf, *xk = tk + nref;
    double psi[KERNEL_NC + 2];
    (void)u;
    anc_estimate(f, nf, t, w, psi);
    const double z = x[(int)cp[CP_STATE]] - reference_at(tk, xk, nref, t);
    normalized_gradient(cp[ANC_GAMMA], z, w, psi, 2 * nf, dw);
}

static void same_measurement(const double *cp, double t, const double *x, const double *w,
                             double *seen)
{
    (void)cp, (void)t, (void)w;
    memcpy(seen, x, sizeof(double) * NX);
}

/* anc-force: the force -theta' psi; the adaptation on the filtered regressor
 * psi_f = [|G_i| sin(w_i t + arg G_i), |G_i| cos(w_i t + arg G_i), ...] (filtered-x) */
static double anc_force_force(const double *cp, double t, const double *x, const double *w)
{
    (void)x;
    return -anc_estimate(cp + CP_HEAD + 3, (int)cp[ANC_NF], t, w, NULL);
}

static void anc_force_derivative(const double *cp, double t, const double *x, const double *w,
                                 const double *u, const kernel_constants_t *nominal, double *dw)
{
    (void)nominal;
    const int nf = (int)cp[ANC_NF], nref = (int)cp[ANC_NREF];
    const double *f = cp + CP_HEAD + 3, *gain = f + nf, *phase = gain + nf;
    const double *tk = phase + nf, *xk = tk + nref;
    double psi[KERNEL_NC + 2], est = 0.0;
    (void)u;
    for (int i = 0; i < nf; ++i) {
        const double ph = 6.283185307179586 * f[i] * t + phase[i];
        psi[2 * i] = gain[i] * sin(ph);
        psi[2 * i + 1] = gain[i] * cos(ph);
        est += w[2 * i] * psi[2 * i] + w[2 * i + 1] * psi[2 * i + 1];
    }
    const double z = x[(int)cp[CP_STATE]] - reference_at(tk, xk, nref, t) + est;
    normalized_gradient(cp[ANC_GAMMA], z, w, psi, 2 * nf, dw);
}

/* ------------------------------------------------ model-based (sim/compensators/baselines.py) */

/* coulomb-ff: head (state: the velocity), Fc, Fv, width; Fc tanh(v / width) + Fv v */
static int no_states(const double *cp) { (void)cp; return 0; }

static double coulomb_ff_force(const double *cp, double t, const double *x, const double *w)
{
    (void)t, (void)w;
    const double v = x[(int)cp[CP_STATE]];
    return cp[CP_HEAD] * tanh(v / cp[CP_HEAD + 2]) + cp[CP_HEAD + 1] * v;
}

static void no_derivative(const double *cp, double t, const double *x, const double *w,
                          const double *u, const kernel_constants_t *nominal, double *dw)
{
    (void)cp, (void)t, (void)x, (void)w, (void)u, (void)nominal, (void)dw;
}

/* lugre-observer: head (state: the velocity), then a friction block of the LuGre parameters
 * (KERNEL_N_FP + 1, as friction.h reads it: 1/vs last). State z_hat:
 * z_hat' = v - |v| z_hat / g(v), force sigma0 z_hat + sigma1 z_hat' + Fv v (eqs. (4)-(5) on
 * the measured v; |v| itself, not a mode: the observer is what sim's class computes). */
static int one_state(const double *cp) { (void)cp; return 1; }

static double lugre_observer_force(const double *cp, double t, const double *x, const double *w)
{
    (void)t;
    const double v = x[(int)cp[CP_STATE]];
    double zdot;
    return lugre_force(cp + CP_HEAD, v >= 0.0 ? 1 : -1, v, w[0], &zdot);
}

static void lugre_observer_derivative(const double *cp, double t, const double *x,
                                      const double *w, const double *u, const kernel_constants_t *nominal, double *dw)
{
    (void)nominal;
    (void)t, (void)u;
    const double v = x[(int)cp[CP_STATE]];
    (void)lugre_force(cp + CP_HEAD, v >= 0.0 ? 1 : -1, v, w[0], dw);
}

/* dob: head (state: the velocity), L, then the nominal (design) plant parameters (NP), whose
 * constants (plant_constants) kernel_init computes once into *nominal.
 * d_hat = xi + L v, force -d_hat; xi' = -L (a(x) + b(x) u), the nominal plant's acceleration
 * of that velocity under the command u with no contact force (Chen et al. 2000). */
#define DOB_NOMINAL (CP_HEAD + 1)

static double dob_force(const double *cp, double t, const double *x, const double *w)
{
    (void)t;
    return -(w[0] + cp[CP_HEAD] * x[(int)cp[CP_STATE]]);
}

static void dob_derivative(const double *cp, double t, const double *x, const double *w,
                           const double *u, const kernel_constants_t *nominal, double *dw)
{
    double uf[NU + NKA], xdot[NX];
    (void)t, (void)w;
    memcpy(uf, u, sizeof(double) * NU);
    for (int c = 0; c < NK; ++c) uf[NU + c] = 0.0;
    plant_dynamics(x, uf, cp + DOB_NOMINAL, nominal, xdot);
    dw[0] = -cp[CP_HEAD] * xdot[(int)cp[CP_STATE]];
}

/* ---------------------------------------------------------------------------- the table */

typedef struct {
    const char *name; /* as sim.compensators.METHODS */
    int (*n_states)(const double *cp);
    void (*measurement)(const double *cp, double t, const double *x, const double *w,
                        double *seen);
    double (*force)(const double *cp, double t, const double *x, const double *w);
    void (*derivative)(const double *cp, double t, const double *x, const double *w,
                       const double *u, const kernel_constants_t *nominal, double *dw);
    int nominal_at; /* where its block holds a nominal plant's NP parameters, or -1 */
} compensator_t;

#define COMPENSATOR_NONE 0
#define N_COMPENSATORS 6
static const compensator_t COMPENSATORS[N_COMPENSATORS] = {
    {"none", no_states, same_measurement, anc_signal_force, no_derivative, -1},
    {"anc-signal", anc_signal_states, anc_signal_measurement, anc_signal_force,
     anc_signal_derivative, -1},
    {"anc-force", anc_signal_states, same_measurement, anc_force_force, anc_force_derivative, -1},
    {"coulomb-ff", no_states, same_measurement, coulomb_ff_force, no_derivative, -1},
    {"lugre-observer", one_state, same_measurement, lugre_observer_force,
     lugre_observer_derivative, -1},
    {"dob", one_state, same_measurement, dob_force, dob_derivative, DOB_NOMINAL},
};

/* The table's names, for a caller that sees only the library (sim/compiled.py). */
const char *kernel_compensator_name(int code)
{
    return code >= 0 && code < N_COMPENSATORS ? COMPENSATORS[code].name : NULL;
}
