/* friction.h: the friction models of the kernel, one table (kernel_friction_models).
 *
 * Part of kernel.c's translation unit (it defines static functions): each model of
 * sim/friction.py once in C, with its parameter names, its internal states, its kind and the
 * functions the kernel calls. sim/compiled.py reads the table's names, parameters, states and
 * kinds from the built library; tests/test_compiled_kernel.py runs each model against its
 * Python class. Equations: the paper's eqs. (2)-(6); Dahl and Karnopp as in sim/friction.py.
 */

#define FC fp[KERNEL_FP_FC]
#define FS fp[KERNEL_FP_FS]
#define VS fp[KERNEL_FP_VS]
#define FV fp[KERNEL_FP_FV]
#define SIGMA0 fp[KERNEL_FP_SIGMA0]
#define SIGMA1 fp[KERNEL_FP_SIGMA1]
#define DV fp[KERNEL_FP_DV]

const char *const kernel_friction_parameter_names[KERNEL_N_FP] = {
    "Fc", "Fs", "vs", "Fv", "sigma0", "sigma1", "dv",
};

/* Sliding magnitude of eqs. (3) and (6): Fc + (Fs - Fc) exp(-(v/vs)^2). fp[FP_INV_VS] = 1 / vs
 * (the kernel stores it after a contact's parameters: a multiplication, not a division, on the
 * hot path). */
#define FP_INV_VS KERNEL_N_FP
static double stribeck(const double *fp, double v)
{
    const double r = v * fp[FP_INV_VS];
    return FC + (FS - FC) * exp(-r * r);
}

/* h'(v) of the Stribeck curve: -2 v / vs^2 (h(v) - Fc). */
static double stribeck_slope(const double *fp, double v, double h)
{
    return -2.0 * v / (VS * VS) * (h - FC);
}

static int finite_parameters(const double *fp)
{
    for (int i = 0; i < KERNEL_N_FP; ++i)
        if (!isfinite(fp[i])) return 0;
    return 1;
}

static double zero_of(const double *fp) { (void)fp; return 0.0; }
static double zero_rate(const double *fp, double v) { (void)fp; (void)v; return 0.0; }
static double coulomb_level(const double *fp) { return FC; }
static double static_level(const double *fp) { return FS; }
static double constant_coulomb(const double *fp, double v) { (void)v; return FC; }

/* ---------------------------------------------------------------------------------- none */

static double none_force(const double *fp, int mode, double v, double z, double *zdot)
{
    (void)fp, (void)mode, (void)v, (void)z;
    *zdot = 0.0;
    return 0.0;
}

static void none_derivatives(const double *fp, int mode, double v, double z, double *d)
{
    (void)fp, (void)mode, (void)v, (void)z;
    d[0] = d[1] = d[2] = d[3] = 0.0;
}

static int none_valid(const double *fp) { (void)fp; return 1; }

/* ------------------------------------------------ static: classic (2), exponential (3) */

/* Slipping: F = mode h(v) + Fv v, sign(v) fixed by the mode. */
static double classic_force(const double *fp, int mode, double v, double z, double *zdot)
{
    (void)z;
    *zdot = 0.0;
    return mode * FC + FV * v;
}

static void classic_derivatives(const double *fp, int mode, double v, double z, double *d)
{
    (void)mode, (void)v, (void)z;
    d[0] = FV;
    d[1] = d[2] = d[3] = 0.0;
}

static int classic_valid(const double *fp)
{
    return finite_parameters(fp) && FC >= 0.0 && FV >= 0.0;
}

static double exponential_force(const double *fp, int mode, double v, double z, double *zdot)
{
    (void)z;
    *zdot = 0.0;
    return mode * stribeck(fp, v) + FV * v;
}

static void exponential_derivatives(const double *fp, int mode, double v, double z, double *d)
{
    (void)z;
    d[0] = mode * stribeck_slope(fp, v, stribeck(fp, v)) + FV;
    d[1] = d[2] = d[3] = 0.0;
}

static int exponential_valid(const double *fp)
{
    return classic_valid(fp) && FS >= FC && VS > 0.0;
}

/* ------------------------------------------------------------------ LuGre, eqs. (4)-(6) */

/* |v| = mode v: the sign is fixed over a step, so no step sees the kink of |v| at v = 0
 * (reversals are located as events). |v| z / g(v) = |v| sigma0 z / h(v), h the Stribeck
 * curve: one division on the path from the state to its derivative. */
static double lugre_force(const double *fp, int mode, double v, double z, double *zdot)
{
    *zdot = v - mode * v * SIGMA0 * z / stribeck(fp, v);
    return SIGMA0 * z + SIGMA1 * *zdot + FV * v; /* eq. (4) */
}

static void lugre_derivatives(const double *fp, int mode, double v, double z, double *d)
{
    const double h = stribeck(fp, v), q = SIGMA0 * z / h;
    const double dzdot_dz = -mode * v * SIGMA0 / h;
    const double dzdot_dv = 1.0 - mode * q + mode * v * q * stribeck_slope(fp, v, h) / h;
    d[0] = SIGMA1 * dzdot_dv + FV;     /* dF/dv */
    d[1] = SIGMA0 + SIGMA1 * dzdot_dz; /* dF/dz */
    d[2] = dzdot_dv;
    d[3] = dzdot_dz;
}

/* sigma0 |v| / h(v): the sliding relaxation rate of z */
static double lugre_rate(const double *fp, double v) { return SIGMA0 * fabs(v) / stribeck(fp, v); }

static int lugre_valid(const double *fp)
{
    return exponential_valid(fp) && FC > 0.0 && SIGMA0 > 0.0 && SIGMA1 >= 0.0;
}

/* ---------------------------------------------------------------------------------- Dahl */

/* zdot = v (1 - sigma0 z sign(v) / Fc), sign(v) = mode; F = sigma0 z + Fv v. */
static double dahl_force(const double *fp, int mode, double v, double z, double *zdot)
{
    *zdot = v * (1.0 - SIGMA0 * z * mode / FC);
    return SIGMA0 * z + FV * v;
}

static void dahl_derivatives(const double *fp, int mode, double v, double z, double *d)
{
    d[0] = FV;
    d[1] = SIGMA0;
    d[2] = 1.0 - SIGMA0 * z * mode / FC;
    d[3] = -v * SIGMA0 * mode / FC;
}

static double dahl_rate(const double *fp, double v) { return SIGMA0 * fabs(v) / FC; }

static int dahl_valid(const double *fp)
{
    return finite_parameters(fp) && FV >= 0.0 && FC > 0.0 && SIGMA0 > 0.0;
}

/* ------------------------------------------------------------------------------ Karnopp */

/* Outside the band |v| >= dv: Fc sign(v) + Fv v (inside, the kernel computes the holding force
 * and clips it to +-Fs: closed_loop). */
static double karnopp_force(const double *fp, int mode, double v, double z, double *zdot)
{
    (void)mode, (void)z;
    *zdot = 0.0;
    return (v > 0.0 ? FC : v < 0.0 ? -FC : 0.0) + FV * v;
}

static void karnopp_derivatives(const double *fp, int mode, double v, double z, double *d)
{
    (void)mode, (void)v, (void)z;
    d[0] = FV;
    d[1] = d[2] = d[3] = 0.0;
}

static int karnopp_valid(const double *fp)
{
    return finite_parameters(fp) && FC >= 0.0 && FV >= 0.0 && FS >= FC && DV > 0.0;
}

/* ---------------------------------------------------------------------------- the table */

/* Every model once: X(name, CODE, parameters it reads, internal states, kind, sliding
 * magnitude, breakaway force, bristle rate); name##_force, name##_derivatives and
 * name##_valid are its functions above. The table and the force dispatch below are both made
 * from this list (the dispatch a switch, so the compiler inlines the force of the hot path). */
#define FRICTION_MODEL_LIST(X)                                                                 \
    X(none, NONE, "", 0, FREE, zero_rate, zero_of, zero_rate)                                   \
    X(classic, CLASSIC, "Fc Fv", 0, STICKING, constant_coulomb, coulomb_level, zero_rate)       \
    X(exponential, EXPONENTIAL, "Fc Fs vs Fv", 0, STICKING, stribeck, static_level, zero_rate)  \
    X(lugre, LUGRE, "Fc Fs vs sigma0 sigma1 Fv", 1, DYNAMIC, stribeck, static_level, lugre_rate) \
    X(dahl, DAHL, "Fc sigma0 Fv", 1, DYNAMIC, constant_coulomb, coulomb_level, dahl_rate)       \
    X(karnopp, KARNOPP, "Fc Fs Fv dv", 0, BAND, constant_coulomb, static_level, zero_rate)

#define FRICTION_TABLE_ROW(name, CODE, parameters, n_states, kind, sliding, breakaway, rate)   \
    [KERNEL_FRICTION_##CODE] = {#name, parameters, n_states, KERNEL_KIND_##kind, name##_force,  \
                                name##_derivatives, sliding, breakaway, rate, name##_valid},

const kernel_friction_model_t kernel_friction_models[KERNEL_N_FRICTION] = {
    FRICTION_MODEL_LIST(FRICTION_TABLE_ROW)
};

/* kernel_friction_models[model].force(fp, mode, v, z, zdot), dispatched by a switch. */
static inline double friction_force(int model, const double *fp, int mode, double v, double z,
                             double *zdot)
{
#define FRICTION_FORCE_CASE(name, CODE, ...)                                                    \
    case KERNEL_FRICTION_##CODE:                                                                \
        return name##_force(fp, mode, v, z, zdot);
    switch (model) {
        FRICTION_MODEL_LIST(FRICTION_FORCE_CASE)
    default:
        *zdot = 0.0;
        return 0.0;
    }
#undef FRICTION_FORCE_CASE
}

#undef FC
#undef FS
#undef VS
#undef FV
#undef SIGMA0
#undef SIGMA1
#undef DV
