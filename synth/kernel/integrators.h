/* integrators.h: the kernel's integrators, one table (METHODS).
 *
 * Part of kernel.c's translation unit (static functions; it needs loop_t, closed_loop and
 * jacobian from there). Each method makes one step of size h from (y, k1 = ydot(y)) in the
 * contacts' modes `mode` under the disturbance d: y1, k_end = ydot(y1), the step's dense
 * output, and the error norm (0 for RK4). Within a step the closed loop is autonomous (the
 * disturbance is constant between breakpoints, the modes fixed), so the nodes c_i are not
 * needed.
 */

/* Dense output on [t0, t0 + h], th1 = 1 - th (r1..r8 are r[0]..r[7]):
 *   degree 4 (RK4, DOPRI5, RODAS4): y(t0 + th h) = r1 + th (r2 + th1 (r3 + th (r4 + th1 r5)));
 *   degree 7 (DOP853):      ... r4 + th1 (r5 + th (r6 + th1 (r7 + th r8))) ...
 * With r5 = 0 this is the cubic Hermite interpolant of the end values and slopes (RK4).
 * A DOP853 step leaves r5..r8 pending: dense_eval computes them on first use. */
typedef struct {
    double t0, h;
    int degree;
    double r[8][NY];
    int pending;       /* DOP853: r5..r8 not yet computed */
    int mode[NKA];     /* the step's contact modes */
    double d;          /* the step's disturbance */
    double k[16][NY];  /* DOP853: the stages k1..k16 */
} dense_t;

static void dop853_dense(loop_t *s, dense_t *q);

static void dense_eval(loop_t *s, dense_t *q, double th, double *y)
{
    const double th1 = 1.0 - th;
    if (q->degree == 4) {
        for (int i = 0; i < NY; ++i)
            y[i] = q->r[0][i] +
                   th * (q->r[1][i] + th1 * (q->r[2][i] + th * (q->r[3][i] + th1 * q->r[4][i])));
        return;
    }
    if (q->pending) dop853_dense(s, q);
    for (int i = 0; i < NY; ++i) {
        const double tail = q->r[4][i] + th * (q->r[5][i] + th1 * (q->r[6][i] + th * q->r[7][i]));
        y[i] = q->r[0][i] + th * (q->r[1][i] + th1 * (q->r[2][i] + th * (q->r[3][i] + th1 * tail)));
    }
}

/* Fill r1..r4 from the end values and slopes (r5 := 0, degree 4; the caller may add more). */
static void dense_hermite(dense_t *q, double t0, double h, const double *y0, const double *y1,
                          const double *k1, const double *k7)
{
    q->t0 = t0;
    q->h = h;
    q->degree = 4;
    q->pending = 0;
    for (int i = 0; i < NY; ++i) {
        const double ydiff = y1[i] - y0[i], bspl = h * k1[i] - ydiff;
        q->r[0][i] = y0[i];
        q->r[1][i] = ydiff;
        q->r[2][i] = bspl;
        q->r[3][i] = ydiff - h * k7[i] - bspl;
        q->r[4][i] = 0.0;
    }
}

/* ------------------------------------------------------------------------------------ RK4 */

/* One RK4 step of size h from (y, k1 = ydot(y)): y1, k7 = ydot(y1), Hermite dense output. */
static double rk4_step(loop_t *s, const int *mode, double d, double t, const double *y,
                       const double *k1, double h, double *y1, double *k7, dense_t *q)
{
    double k2[NY], k3[NY], k4[NY], w[NY];
    for (int i = 0; i < NY; ++i) w[i] = y[i] + 0.5 * h * k1[i];
    closed_loop(s, mode, d, w, k2, NULL, NULL);
    for (int i = 0; i < NY; ++i) w[i] = y[i] + 0.5 * h * k2[i];
    closed_loop(s, mode, d, w, k3, NULL, NULL);
    for (int i = 0; i < NY; ++i) w[i] = y[i] + h * k3[i];
    closed_loop(s, mode, d, w, k4, NULL, NULL);
    for (int i = 0; i < NY; ++i) y1[i] = y[i] + h / 6.0 * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i]);
    closed_loop(s, mode, d, y1, k7, NULL, NULL);
    dense_hermite(q, t, h, y, y1, k1, k7);
    return 0.0;
}

/* --------------------------------------------------------------------------------- DOPRI5 */

/* Dormand & Prince, "A family of embedded Runge-Kutta formulae", J. Comp. Appl. Math. 6
 * (1980); dense output of Hairer, Norsett & Wanner, Solving ODE I, sec. II.6 (DOPRI5). */
static const double A21 = 1.0 / 5.0;
static const double A31 = 3.0 / 40.0, A32 = 9.0 / 40.0;
static const double A41 = 44.0 / 45.0, A42 = -56.0 / 15.0, A43 = 32.0 / 9.0;
static const double A51 = 19372.0 / 6561.0, A52 = -25360.0 / 2187.0, A53 = 64448.0 / 6561.0,
                    A54 = -212.0 / 729.0;
static const double A61 = 9017.0 / 3168.0, A62 = -355.0 / 33.0, A63 = 46732.0 / 5247.0,
                    A64 = 49.0 / 176.0, A65 = -5103.0 / 18656.0;
static const double A71 = 35.0 / 384.0, A73 = 500.0 / 1113.0, A74 = 125.0 / 192.0,
                    A75 = -2187.0 / 6784.0, A76 = 11.0 / 84.0;
static const double E1 = 71.0 / 57600.0, E3 = -71.0 / 16695.0, E4 = 71.0 / 1920.0,
                    E5 = -17253.0 / 339200.0, E6 = 22.0 / 525.0, E7 = -1.0 / 40.0;
static const double D1 = -12715105075.0 / 11282082432.0, D3 = 87487479700.0 / 32700410799.0,
                    D4 = -10690763975.0 / 1880347072.0, D5 = 701980252875.0 / 199316789632.0,
                    D6 = -1453857185.0 / 822651844.0, D7 = 69997945.0 / 29380423.0;

/* (e / sk_i)^2 for component i of a step's error estimate e, sk_i = atol + rtol max(|y_i|,
 * |y1_i|). A method's error norm sums it over the plant states, then over s->err_extra (two
 * loops: the first of a length the compiler knows). */
static inline double scaled_square(const loop_t *s, const double *y, const double *y1, int i,
                                   double e)
{
    const double sk = s->atol + s->rtol * larger(fabs(y[i]), fabs(y1[i]));
    return (e / sk) * (e / sk);
}

/* DOPRI5's error estimate of component i. */
static inline double dopri5_error(const double *k1, const double *k3, const double *k4,
                                  const double *k5, const double *k6, const double *k7, double h,
                                  int i)
{
    return h * (E1 * k1[i] + E3 * k3[i] + E4 * k4[i] + E5 * k5[i] + E6 * k6[i] + E7 * k7[i]);
}

/* One DOPRI5 step of size h from (y, k1): y1 (5th order), k7 = ydot(y1), dense output;
 * returns the error norm of the embedded 4th-order estimate. */
static double dopri5_step(loop_t *s, const int *mode, double d, double t, const double *y,
                          const double *k1, double h, double *y1, double *k7, dense_t *q)
{
    double k2[NY], k3[NY], k4[NY], k5[NY], k6[NY], w[NY];
    for (int i = 0; i < NY; ++i) w[i] = y[i] + h * A21 * k1[i];
    closed_loop(s, mode, d, w, k2, NULL, NULL);
    for (int i = 0; i < NY; ++i) w[i] = y[i] + h * (A31 * k1[i] + A32 * k2[i]);
    closed_loop(s, mode, d, w, k3, NULL, NULL);
    for (int i = 0; i < NY; ++i) w[i] = y[i] + h * (A41 * k1[i] + A42 * k2[i] + A43 * k3[i]);
    closed_loop(s, mode, d, w, k4, NULL, NULL);
    for (int i = 0; i < NY; ++i)
        w[i] = y[i] + h * (A51 * k1[i] + A52 * k2[i] + A53 * k3[i] + A54 * k4[i]);
    closed_loop(s, mode, d, w, k5, NULL, NULL);
    for (int i = 0; i < NY; ++i)
        w[i] = y[i] + h * (A61 * k1[i] + A62 * k2[i] + A63 * k3[i] + A64 * k4[i] + A65 * k5[i]);
    closed_loop(s, mode, d, w, k6, NULL, NULL);
    for (int i = 0; i < NY; ++i)
        y1[i] = y[i] + h * (A71 * k1[i] + A73 * k3[i] + A74 * k4[i] + A75 * k5[i] + A76 * k6[i]);
    closed_loop(s, mode, d, y1, k7, NULL, NULL);
    double sum = 0.0;
    for (int i = 0; i < NX; ++i)
        sum += scaled_square(s, y, y1, i, dopri5_error(k1, k3, k4, k5, k6, k7, h, i));
    for (int j = 0; j < s->ne - NX; ++j) {
        const int i = s->err_extra[j];
        sum += scaled_square(s, y, y1, i, dopri5_error(k1, k3, k4, k5, k6, k7, h, i));
    }
    dense_hermite(q, t, h, y, y1, k1, k7);
    for (int i = 0; i < NY; ++i)
        q->r[4][i] = h * (D1 * k1[i] + D3 * k3[i] + D4 * k4[i] + D5 * k5[i] + D6 * k6[i] +
                          D7 * k7[i]);
    return sqrt(sum / s->ne);
}

/* --------------------------------------------------------------------------------- DOP853 */

/* DOP853: the explicit Runge-Kutta pair of order 8(5, 3) of Dormand & Prince, with the
 * code and coefficients of Hairer (Hairer, Norsett & Wanner, Solving ODE I, 2nd ed.,
 * sec. II.10, dop853.f): 12 stages and FSAL (12 right-hand sides per step), error
 * err = |h| err5^2 / sqrt(ne (err5^2 + 0.01 err3^2)) from the 5th- and 3rd-order
 * estimators (err5, err3: sums of squares of the scaled estimates), 7th-order dense
 * output from 3 extra stages. The extra stages are computed only when a step's
 * interior is needed (an output time inside it or an event to locate): dop853_dense. */
static const double DP8_A_2_1 = 5.26001519587677318785587544488e-2;
static const double DP8_A_3_1 = 1.97250569845378994544595329183e-2;
static const double DP8_A_3_2 = 5.91751709536136983633785987549e-2;
static const double DP8_A_4_1 = 2.95875854768068491816892993775e-2;
static const double DP8_A_4_3 = 8.87627564304205475450678981324e-2;
static const double DP8_A_5_1 = 2.41365134159266685502369798665e-1;
static const double DP8_A_5_3 = -8.84549479328286085344864962717e-1;
static const double DP8_A_5_4 = 9.24834003261792003115737966543e-1;
static const double DP8_A_6_1 = 3.7037037037037037037037037037e-2;
static const double DP8_A_6_4 = 1.70828608729473871279604482173e-1;
static const double DP8_A_6_5 = 1.25467687566822425016691814123e-1;
static const double DP8_A_7_1 = 3.7109375e-2;
static const double DP8_A_7_4 = 1.70252211019544039314978060272e-1;
static const double DP8_A_7_5 = 6.02165389804559606850219397283e-2;
static const double DP8_A_7_6 = -1.7578125e-2;
static const double DP8_A_8_1 = 3.70920001185047927108779319836e-2;
static const double DP8_A_8_4 = 1.70383925712239993810214054705e-1;
static const double DP8_A_8_5 = 1.07262030446373284651809199168e-1;
static const double DP8_A_8_6 = -1.53194377486244017527936158236e-2;
static const double DP8_A_8_7 = 8.27378916381402288758473766002e-3;
static const double DP8_A_9_1 = 6.24110958716075717114429577812e-1;
static const double DP8_A_9_4 = -3.36089262944694129406857109825;
static const double DP8_A_9_5 = -8.68219346841726006818189891453e-1;
static const double DP8_A_9_6 = 2.75920996994467083049415600797e1;
static const double DP8_A_9_7 = 2.01540675504778934086186788979e1;
static const double DP8_A_9_8 = -4.34898841810699588477366255144e1;
static const double DP8_A_10_1 = 4.77662536438264365890433908527e-1;
static const double DP8_A_10_4 = -2.48811461997166764192642586468;
static const double DP8_A_10_5 = -5.90290826836842996371446475743e-1;
static const double DP8_A_10_6 = 2.12300514481811942347288949897e1;
static const double DP8_A_10_7 = 1.52792336328824235832596922938e1;
static const double DP8_A_10_8 = -3.32882109689848629194453265587e1;
static const double DP8_A_10_9 = -2.03312017085086261358222928593e-2;
static const double DP8_A_11_1 = -9.3714243008598732571704021658e-1;
static const double DP8_A_11_4 = 5.18637242884406370830023853209;
static const double DP8_A_11_5 = 1.09143734899672957818500254654;
static const double DP8_A_11_6 = -8.14978701074692612513997267357;
static const double DP8_A_11_7 = -1.85200656599969598641566180701e1;
static const double DP8_A_11_8 = 2.27394870993505042818970056734e1;
static const double DP8_A_11_9 = 2.49360555267965238987089396762;
static const double DP8_A_11_10 = -3.0467644718982195003823669022;
static const double DP8_A_12_1 = 2.27331014751653820792359768449;
static const double DP8_A_12_4 = -1.05344954667372501984066689879e1;
static const double DP8_A_12_5 = -2.00087205822486249909675718444;
static const double DP8_A_12_6 = -1.79589318631187989172765950534e1;
static const double DP8_A_12_7 = 2.79488845294199600508499808837e1;
static const double DP8_A_12_8 = -2.85899827713502369474065508674;
static const double DP8_A_12_9 = -8.87285693353062954433549289258;
static const double DP8_A_12_10 = 1.23605671757943030647266201528e1;
static const double DP8_A_12_11 = 6.43392746015763530355970484046e-1;
static const double DP8_B_1 = 5.42937341165687622380535766363e-2;
static const double DP8_B_6 = 4.45031289275240888144113950566;
static const double DP8_B_7 = 1.89151789931450038304281599044;
static const double DP8_B_8 = -5.8012039600105847814672114227;
static const double DP8_B_9 = 3.1116436695781989440891606237e-1;
static const double DP8_B_10 = -1.52160949662516078556178806805e-1;
static const double DP8_B_11 = 2.01365400804030348374776537501e-1;
static const double DP8_B_12 = 4.47106157277725905176885569043e-2;
static const double DP8_A_14_1 = 5.61675022830479523392909219681e-2;
static const double DP8_A_14_7 = 2.53500210216624811088794765333e-1;
static const double DP8_A_14_8 = -2.46239037470802489917441475441e-1;
static const double DP8_A_14_9 = -1.24191423263816360469010140626e-1;
static const double DP8_A_14_10 = 1.5329179827876569731206322685e-1;
static const double DP8_A_14_11 = 8.20105229563468988491666602057e-3;
static const double DP8_A_14_12 = 7.56789766054569976138603589584e-3;
static const double DP8_A_14_13 = -8.298e-3;
static const double DP8_A_15_1 = 3.18346481635021405060768473261e-2;
static const double DP8_A_15_6 = 2.83009096723667755288322961402e-2;
static const double DP8_A_15_7 = 5.35419883074385676223797384372e-2;
static const double DP8_A_15_8 = -5.49237485713909884646569340306e-2;
static const double DP8_A_15_11 = -1.08347328697249322858509316994e-4;
static const double DP8_A_15_12 = 3.82571090835658412954920192323e-4;
static const double DP8_A_15_13 = -3.40465008687404560802977114492e-4;
static const double DP8_A_15_14 = 1.41312443674632500278074618366e-1;
static const double DP8_A_16_1 = -4.28896301583791923408573538692e-1;
static const double DP8_A_16_6 = -4.69762141536116384314449447206;
static const double DP8_A_16_7 = 7.68342119606259904184240953878;
static const double DP8_A_16_8 = 4.06898981839711007970213554331;
static const double DP8_A_16_9 = 3.56727187455281109270669543021e-1;
static const double DP8_A_16_13 = -1.39902416515901462129418009734e-3;
static const double DP8_A_16_14 = 2.9475147891527723389556272149;
static const double DP8_A_16_15 = -9.15095847217987001081870187138;
static const double DP8_E5_1 = 0.1312004499419488073250102996e-1;
static const double DP8_E5_6 = -0.1225156446376204440720569753e+1;
static const double DP8_E5_7 = -0.4957589496572501915214079952;
static const double DP8_E5_8 = 0.1664377182454986536961530415e+1;
static const double DP8_E5_9 = -0.3503288487499736816886487290;
static const double DP8_E5_10 = 0.3341791187130174790297318841;
static const double DP8_E5_11 = 0.8192320648511571246570742613e-1;
static const double DP8_E5_12 = -0.2235530786388629525884427845e-1;
static const double DP8_BHH_1 = 0.244094488188976377952755905512;
static const double DP8_BHH_9 = 0.733846688281611857341361741547;
static const double DP8_BHH_12 = 0.220588235294117647058823529412e-1;
static const double DP8_D_4_1 = -0.84289382761090128651353491142e+1;
static const double DP8_D_4_6 = 0.56671495351937776962531783590;
static const double DP8_D_4_7 = -0.30689499459498916912797304727e+1;
static const double DP8_D_4_8 = 0.23846676565120698287728149680e+1;
static const double DP8_D_4_9 = 0.21170345824450282767155149946e+1;
static const double DP8_D_4_10 = -0.87139158377797299206789907490;
static const double DP8_D_4_11 = 0.22404374302607882758541771650e+1;
static const double DP8_D_4_12 = 0.63157877876946881815570249290;
static const double DP8_D_4_13 = -0.88990336451333310820698117400e-1;
static const double DP8_D_4_14 = 0.18148505520854727256656404962e+2;
static const double DP8_D_4_15 = -0.91946323924783554000451984436e+1;
static const double DP8_D_4_16 = -0.44360363875948939664310572000e+1;
static const double DP8_D_5_1 = 0.10427508642579134603413151009e+2;
static const double DP8_D_5_6 = 0.24228349177525818288430175319e+3;
static const double DP8_D_5_7 = 0.16520045171727028198505394887e+3;
static const double DP8_D_5_8 = -0.37454675472269020279518312152e+3;
static const double DP8_D_5_9 = -0.22113666853125306036270938578e+2;
static const double DP8_D_5_10 = 0.77334326684722638389603898808e+1;
static const double DP8_D_5_11 = -0.30674084731089398182061213626e+2;
static const double DP8_D_5_12 = -0.93321305264302278729567221706e+1;
static const double DP8_D_5_13 = 0.15697238121770843886131091075e+2;
static const double DP8_D_5_14 = -0.31139403219565177677282850411e+2;
static const double DP8_D_5_15 = -0.93529243588444783865713862664e+1;
static const double DP8_D_5_16 = 0.35816841486394083752465898540e+2;
static const double DP8_D_6_1 = 0.19985053242002433820987653617e+2;
static const double DP8_D_6_6 = -0.38703730874935176555105901742e+3;
static const double DP8_D_6_7 = -0.18917813819516756882830838328e+3;
static const double DP8_D_6_8 = 0.52780815920542364900561016686e+3;
static const double DP8_D_6_9 = -0.11573902539959630126141871134e+2;
static const double DP8_D_6_10 = 0.68812326946963000169666922661e+1;
static const double DP8_D_6_11 = -0.10006050966910838403183860980e+1;
static const double DP8_D_6_12 = 0.77771377980534432092869265740;
static const double DP8_D_6_13 = -0.27782057523535084065932004339e+1;
static const double DP8_D_6_14 = -0.60196695231264120758267380846e+2;
static const double DP8_D_6_15 = 0.84320405506677161018159903784e+2;
static const double DP8_D_6_16 = 0.11992291136182789328035130030e+2;
static const double DP8_D_7_1 = -0.25693933462703749003312586129e+2;
static const double DP8_D_7_6 = -0.15418974869023643374053993627e+3;
static const double DP8_D_7_7 = -0.23152937917604549567536039109e+3;
static const double DP8_D_7_8 = 0.35763911791061412378285349910e+3;
static const double DP8_D_7_9 = 0.93405324183624310003907691704e+2;
static const double DP8_D_7_10 = -0.37458323136451633156875139351e+2;
static const double DP8_D_7_11 = 0.10409964950896230045147246184e+3;
static const double DP8_D_7_12 = 0.29840293426660503123344363579e+2;
static const double DP8_D_7_13 = -0.43533456590011143754432175058e+2;
static const double DP8_D_7_14 = 0.96324553959188282948394950600e+2;
static const double DP8_D_7_15 = -0.39177261675615439165231486172e+2;
static const double DP8_D_7_16 = -0.14972683625798562581422125276e+3;

/* Component i of DOP853's 3rd- and 5th-order error estimates (b: the 8th-order weights' sum
 * of the stages). */
static inline double dop853_error3(const double *b, double (*k)[NY], int i)
{
    return b[i] - (DP8_BHH_1 * k[0][i] + DP8_BHH_9 * k[8][i] + DP8_BHH_12 * k[11][i]);
}

static inline double dop853_error5(double (*k)[NY], int i)
{
    return DP8_E5_1 * k[0][i] + DP8_E5_6 * k[5][i] + DP8_E5_7 * k[6][i] + DP8_E5_8 * k[7][i]
           + DP8_E5_9 * k[8][i] + DP8_E5_10 * k[9][i] + DP8_E5_11 * k[10][i]
           + DP8_E5_12 * k[11][i];
}

/* One DOP853 step of size h from (y, k1): y1 (8th order), k13 = ydot(y1), the dense
 * output's Hermite part (the rest pending); returns the error norm. */
static double dop853_step(loop_t *s, const int *mode, double d, double t, const double *y,
                          const double *k1, double h, double *y1, double *k13,
                          dense_t *q)
{
    double(*k)[NY] = q->k, w[NY], b[NY];
    memcpy(q->mode, mode, sizeof q->mode);
    q->d = d;
    memcpy(k[0], k1, sizeof k[0]);
    for (int i = 0; i < NY; ++i)
        w[i] = y[i] + h * (DP8_A_2_1 * k[0][i]);
    closed_loop(s, mode, d, w, k[1], NULL, NULL);
    for (int i = 0; i < NY; ++i)
        w[i] = y[i] + h * (DP8_A_3_1 * k[0][i] + DP8_A_3_2 * k[1][i]);
    closed_loop(s, mode, d, w, k[2], NULL, NULL);
    for (int i = 0; i < NY; ++i)
        w[i] = y[i] + h * (DP8_A_4_1 * k[0][i] + DP8_A_4_3 * k[2][i]);
    closed_loop(s, mode, d, w, k[3], NULL, NULL);
    for (int i = 0; i < NY; ++i)
        w[i] = y[i] + h * (DP8_A_5_1 * k[0][i] + DP8_A_5_3 * k[2][i] + DP8_A_5_4 * k[3][i]);
    closed_loop(s, mode, d, w, k[4], NULL, NULL);
    for (int i = 0; i < NY; ++i)
        w[i] = y[i] + h * (DP8_A_6_1 * k[0][i] + DP8_A_6_4 * k[3][i] + DP8_A_6_5 * k[4][i]);
    closed_loop(s, mode, d, w, k[5], NULL, NULL);
    for (int i = 0; i < NY; ++i)
        w[i] = y[i] + h * (DP8_A_7_1 * k[0][i] + DP8_A_7_4 * k[3][i] + DP8_A_7_5 * k[4][i]
                           + DP8_A_7_6 * k[5][i]);
    closed_loop(s, mode, d, w, k[6], NULL, NULL);
    for (int i = 0; i < NY; ++i)
        w[i] = y[i] + h * (DP8_A_8_1 * k[0][i] + DP8_A_8_4 * k[3][i] + DP8_A_8_5 * k[4][i]
                           + DP8_A_8_6 * k[5][i] + DP8_A_8_7 * k[6][i]);
    closed_loop(s, mode, d, w, k[7], NULL, NULL);
    for (int i = 0; i < NY; ++i)
        w[i] = y[i] + h * (DP8_A_9_1 * k[0][i] + DP8_A_9_4 * k[3][i] + DP8_A_9_5 * k[4][i]
                           + DP8_A_9_6 * k[5][i] + DP8_A_9_7 * k[6][i] + DP8_A_9_8 * k[7][i]);
    closed_loop(s, mode, d, w, k[8], NULL, NULL);
    for (int i = 0; i < NY; ++i)
        w[i] = y[i] + h * (DP8_A_10_1 * k[0][i] + DP8_A_10_4 * k[3][i] + DP8_A_10_5 * k[4][i]
                           + DP8_A_10_6 * k[5][i] + DP8_A_10_7 * k[6][i] + DP8_A_10_8 * k[7][i]
                           + DP8_A_10_9 * k[8][i]);
    closed_loop(s, mode, d, w, k[9], NULL, NULL);
    for (int i = 0; i < NY; ++i)
        w[i] = y[i] + h * (DP8_A_11_1 * k[0][i] + DP8_A_11_4 * k[3][i] + DP8_A_11_5 * k[4][i]
                           + DP8_A_11_6 * k[5][i] + DP8_A_11_7 * k[6][i] + DP8_A_11_8 * k[7][i]
                           + DP8_A_11_9 * k[8][i] + DP8_A_11_10 * k[9][i]);
    closed_loop(s, mode, d, w, k[10], NULL, NULL);
    for (int i = 0; i < NY; ++i)
        w[i] = y[i] + h * (DP8_A_12_1 * k[0][i] + DP8_A_12_4 * k[3][i] + DP8_A_12_5 * k[4][i]
                           + DP8_A_12_6 * k[5][i] + DP8_A_12_7 * k[6][i] + DP8_A_12_8 * k[7][i]
                           + DP8_A_12_9 * k[8][i] + DP8_A_12_10 * k[9][i]
                           + DP8_A_12_11 * k[10][i]);
    closed_loop(s, mode, d, w, k[11], NULL, NULL);
    for (int i = 0; i < NY; ++i) {
        b[i] = DP8_B_1 * k[0][i] + DP8_B_6 * k[5][i] + DP8_B_7 * k[6][i] + DP8_B_8 * k[7][i]
               + DP8_B_9 * k[8][i] + DP8_B_10 * k[9][i] + DP8_B_11 * k[10][i]
               + DP8_B_12 * k[11][i];
        y1[i] = y[i] + h * b[i];
    }
    closed_loop(s, mode, d, y1, k[12], NULL, NULL);
    memcpy(k13, k[12], sizeof k[12]);
    const int ne = s->ne;
    double err5 = 0.0, err3 = 0.0;
    for (int i = 0; i < NX; ++i) {
        err3 += scaled_square(s, y, y1, i, dop853_error3(b, k, i));
        err5 += scaled_square(s, y, y1, i, dop853_error5(k, i));
    }
    for (int j = 0; j < ne - NX; ++j) {
        const int i = s->err_extra[j];
        err3 += scaled_square(s, y, y1, i, dop853_error3(b, k, i));
        err5 += scaled_square(s, y, y1, i, dop853_error5(k, i));
    }
    double deno = err5 + 0.01 * err3;
    if (deno <= 0.0) deno = 1.0;
    dense_hermite(q, t, h, y, y1, k[0], k[12]);
    q->degree = 7;
    q->pending = 1;
    return fabs(h) * err5 / sqrt(ne * deno);
}

/* The 7th-order part r5..r8 of a DOP853 step's dense output: stages 14-16 from the
 * step's start y = r1, then r_{m+1} = h sum_j d_mj k_j (m = 4..7). */
static void dop853_dense(loop_t *s, dense_t *q)
{
    double(*k)[NY] = q->k, w[NY];
    const double h = q->h, *y = q->r[0];
    for (int i = 0; i < NY; ++i)
        w[i] = y[i] + h * (DP8_A_14_1 * k[0][i] + DP8_A_14_7 * k[6][i] + DP8_A_14_8 * k[7][i]
                           + DP8_A_14_9 * k[8][i] + DP8_A_14_10 * k[9][i]
                           + DP8_A_14_11 * k[10][i] + DP8_A_14_12 * k[11][i]
                           + DP8_A_14_13 * k[12][i]);
    closed_loop(s, q->mode, q->d, w, k[13], NULL, NULL);
    for (int i = 0; i < NY; ++i)
        w[i] = y[i] + h * (DP8_A_15_1 * k[0][i] + DP8_A_15_6 * k[5][i] + DP8_A_15_7 * k[6][i]
                           + DP8_A_15_8 * k[7][i] + DP8_A_15_11 * k[10][i]
                           + DP8_A_15_12 * k[11][i] + DP8_A_15_13 * k[12][i]
                           + DP8_A_15_14 * k[13][i]);
    closed_loop(s, q->mode, q->d, w, k[14], NULL, NULL);
    for (int i = 0; i < NY; ++i)
        w[i] = y[i] + h * (DP8_A_16_1 * k[0][i] + DP8_A_16_6 * k[5][i] + DP8_A_16_7 * k[6][i]
                           + DP8_A_16_8 * k[7][i] + DP8_A_16_9 * k[8][i]
                           + DP8_A_16_13 * k[12][i] + DP8_A_16_14 * k[13][i]
                           + DP8_A_16_15 * k[14][i]);
    closed_loop(s, q->mode, q->d, w, k[15], NULL, NULL);
    for (int i = 0; i < NY; ++i) {
        q->r[4][i] = h * (DP8_D_4_1 * k[0][i] + DP8_D_4_6 * k[5][i] + DP8_D_4_7 * k[6][i]
                          + DP8_D_4_8 * k[7][i] + DP8_D_4_9 * k[8][i] + DP8_D_4_10 * k[9][i]
                          + DP8_D_4_11 * k[10][i] + DP8_D_4_12 * k[11][i]
                          + DP8_D_4_13 * k[12][i] + DP8_D_4_14 * k[13][i]
                          + DP8_D_4_15 * k[14][i] + DP8_D_4_16 * k[15][i]);
        q->r[5][i] = h * (DP8_D_5_1 * k[0][i] + DP8_D_5_6 * k[5][i] + DP8_D_5_7 * k[6][i]
                          + DP8_D_5_8 * k[7][i] + DP8_D_5_9 * k[8][i] + DP8_D_5_10 * k[9][i]
                          + DP8_D_5_11 * k[10][i] + DP8_D_5_12 * k[11][i]
                          + DP8_D_5_13 * k[12][i] + DP8_D_5_14 * k[13][i]
                          + DP8_D_5_15 * k[14][i] + DP8_D_5_16 * k[15][i]);
        q->r[6][i] = h * (DP8_D_6_1 * k[0][i] + DP8_D_6_6 * k[5][i] + DP8_D_6_7 * k[6][i]
                          + DP8_D_6_8 * k[7][i] + DP8_D_6_9 * k[8][i] + DP8_D_6_10 * k[9][i]
                          + DP8_D_6_11 * k[10][i] + DP8_D_6_12 * k[11][i]
                          + DP8_D_6_13 * k[12][i] + DP8_D_6_14 * k[13][i]
                          + DP8_D_6_15 * k[14][i] + DP8_D_6_16 * k[15][i]);
        q->r[7][i] = h * (DP8_D_7_1 * k[0][i] + DP8_D_7_6 * k[5][i] + DP8_D_7_7 * k[6][i]
                          + DP8_D_7_8 * k[7][i] + DP8_D_7_9 * k[8][i] + DP8_D_7_10 * k[9][i]
                          + DP8_D_7_11 * k[10][i] + DP8_D_7_12 * k[11][i]
                          + DP8_D_7_13 * k[12][i] + DP8_D_7_14 * k[13][i]
                          + DP8_D_7_15 * k[14][i] + DP8_D_7_16 * k[15][i]);
    }
    q->pending = 0;
    s->n_dense++;
}

/* --------------------------------------------------------------------------------- RODAS4 */

/* RODAS4: Hairer & Wanner's stiffly accurate Rosenbrock method of order 4 (6 stages, embedded
 * order 3), Solving ODE II (1996), sec. IV.7, coefficients of rodas.f in the C-form of KPP
 * (Sandu et al.): with G = I / (gamma h) - J,
 *   G K_i = f(y + sum_j A_ij K_j) + sum_j (C_ij / h) K_j,  y1 = y + sum_i M_i K_i,
 *   error = K_6 (the difference to the embedded solution).
 * J = df/dy analytic (kernel.c: jacobian; the method is a Rosenbrock, not a W, method, so its
 * order assumes an exact J), by central differences only with a held contact. Linearly
 * implicit: the stiff bristle mode costs no step-size limit. Dense output: cubic Hermite from
 * the step's end values and slopes. A and C are strictly lower triangular, stored by rows:
 * stage i = 2..6 (1-based) reads A[(i-1)(i-2)/2 + j - 1], j = 1..i-1. */
static const double RODAS4_GAMMA = 0.25;
static const double RODAS4_A[15] = {
    1.544000000000000, 0.9466785280815826, 0.2557011698983284, 3.314825187068521,
    2.896124015972201, 0.9986419139977817, 1.221224509226641, 6.019134481288629,
    12.53708332932087, -0.6878860361058950, 1.221224509226641, 6.019134481288629,
    12.53708332932087, -0.6878860361058950, 1.0};
static const double RODAS4_C[15] = {
    -5.668800000000000, -2.430093356833875, -0.2063599157091915, -0.1073529058151375,
    -9.594562251023355, -20.47028614809616, 7.496443313967647, -10.24680431464352,
    -33.99990352819905, 11.70890893206160, 8.083246795921522, -7.981132988064893,
    -31.52159432874371, 16.31930543123136, -6.058818238834054};
static const double RODAS4_M[6] = {
    1.221224509226641, 6.019134481288629, 12.53708332932087, -0.6878860361058950, 1.0, 1.0};

/* LU factorisation with partial pivoting of the NY x NY matrix A in place; 0 if singular. */
static int lu_factor(double A[NY][NY], int piv[NY])
{
    for (int k = 0; k < NY; ++k) {
        int p = k;
        for (int i = k + 1; i < NY; ++i)
            if (fabs(A[i][k]) > fabs(A[p][k])) p = i;
        piv[k] = p;
        if (A[p][k] == 0.0) return 0;
        if (p != k) /* columns k.. only: the multipliers left of k stay with their rows, as
                     * lu_solve, which exchanges b step by step, expects (LINPACK's dgefa) */
            for (int j = k; j < NY; ++j) {
                const double tmp = A[k][j];
                A[k][j] = A[p][j];
                A[p][j] = tmp;
            }
        for (int i = k + 1; i < NY; ++i) {
            const double l = A[i][k] / A[k][k];
            A[i][k] = l;
            for (int j = k + 1; j < NY; ++j) A[i][j] -= l * A[k][j];
        }
    }
    return 1;
}

/* Solve (LU) x = b in place, with the pivots of lu_factor (A is not modified). */
static void lu_solve(double A[NY][NY], const int piv[NY], double *b)
{
    for (int k = 0; k < NY; ++k) {
        const double tmp = b[k];
        b[k] = b[piv[k]];
        b[piv[k]] = tmp;
        for (int i = k + 1; i < NY; ++i) b[i] -= A[i][k] * b[k];
    }
    for (int k = NY - 1; k >= 0; --k) {
        for (int j = k + 1; j < NY; ++j) b[k] -= A[k][j] * b[j];
        b[k] /= A[k][k];
    }
}

/* One RODAS4 step of size h from (y, k1 = f(y)): y1, k7 = f(y1), Hermite dense output;
 * returns the error norm (NaN if the iteration matrix is singular: the step is rejected). */
static double rodas4_step(loop_t *s, const int *mode, double d, double t, const double *y,
                          const double *k1, double h, double *y1, double *k7, dense_t *q)
{
    double J[NY][NY], G[NY][NY], K[6][NY], w[NY], f[NY];
    int piv[NY];
    jacobian(s, mode, d, y, J);
    for (int i = 0; i < NY; ++i)
        for (int j = 0; j < NY; ++j) G[i][j] = (i == j ? 1.0 / (RODAS4_GAMMA * h) : 0.0) - J[i][j];
    if (!lu_factor(G, piv)) return NAN;
    for (int st = 0; st < 6; ++st) {
        const int base = st * (st - 1) / 2; /* row st of the strictly lower triangles */
        if (st == 0) {
            memcpy(f, k1, sizeof f);
        } else {
            memcpy(w, y, sizeof w);
            for (int j = 0; j < st; ++j)
                for (int i = 0; i < NY; ++i) w[i] += RODAS4_A[base + j] * K[j][i];
            closed_loop(s, mode, d, w, f, NULL, NULL);
        }
        for (int i = 0; i < NY; ++i) {
            K[st][i] = f[i];
            for (int j = 0; j < st; ++j) K[st][i] += RODAS4_C[base + j] / h * K[j][i];
        }
        lu_solve(G, piv, K[st]);
    }
    for (int i = 0; i < NY; ++i) {
        y1[i] = y[i];
        for (int j = 0; j < 6; ++j) y1[i] += RODAS4_M[j] * K[j][i];
    }
    closed_loop(s, mode, d, y1, k7, NULL, NULL);
    double sum = 0.0;
    for (int i = 0; i < NX; ++i) sum += scaled_square(s, y, y1, i, K[5][i]);
    for (int j = 0; j < s->ne - NX; ++j)
        sum += scaled_square(s, y, y1, s->err_extra[j], K[5][s->err_extra[j]]);
    dense_hermite(q, t, h, y, y1, k1, k7);
    return sqrt(sum / s->ne);
}

/* ------------------------------------------------------------------------------ the table */

typedef double (*step_function)(loop_t *s, const int *mode, double d, double t, const double *y,
                                const double *k1, double h, double *y1, double *k_end,
                                dense_t *q);

/* A method and its step-size control (Hairer's controllers, safety 0.9): h_new / h in
 * [1 / fac_max, 1 / fac_min] from err^exponent, with the PI term err_old^-beta (DOPRI5). */
typedef struct {
    step_function step;
    int adaptive;       /* 0: fixed step h */
    int order;          /* of the starting-step estimate */
    double exponent;    /* of the error in the step-size factor */
    double beta;        /* PI memory (0: an I controller) */
    double fac_max;     /* largest shrink on rejection: h / fac_max */
    double fac_min;     /* largest growth: h / fac_min */
} method_t;

static const method_t METHODS[KERNEL_N_METHODS] = {
    /* RK4: classical, fixed step */
    {rk4_step, 0, 4, 0.0, 0.0, 1.0, 1.0},
    /* DOPRI5: PI, beta = 0.04, h_new / h in [0.2, 10] (dopri5.f defaults) */
    {dopri5_step, 1, 5, 0.17, 0.04, 5.0, 0.1},
    /* DOP853: I, h_new / h in [0.333, 6] (dop853.f) */
    {dop853_step, 1, 8, 0.125, 0.0, 1.0 / 0.333, 1.0 / 6.0},
    /* RODAS4: I, err^(1/4), h_new / h in [0.2, 6] (rodas.f) */
    {rodas4_step, 1, 4, 0.25, 0.0, 5.0, 1.0 / 6.0},
};

const char *const kernel_method_names[KERNEL_N_METHODS] = {"rk4", "dopri5", "dop853", "rodas4"};

/* METHODS[s->method].step(s, ...), by a switch on the method: direct calls, which the compiler
 * may inline into the integration loop (the call through the table's pointer cost about 2 % of
 * a SIPC LuGre DOPRI5 run, bench/kernel_regression_bench.py). */
static inline double method_step(loop_t *s, const int *mode, double d, double t, double h,
                                 double *y1, double *k_end, dense_t *q)
{
    switch (s->method) {
    case KERNEL_RK4: return rk4_step(s, mode, d, t, s->y, s->k1, h, y1, k_end, q);
    case KERNEL_DOPRI5: return dopri5_step(s, mode, d, t, s->y, s->k1, h, y1, k_end, q);
    case KERNEL_DOP853: return dop853_step(s, mode, d, t, s->y, s->k1, h, y1, k_end, q);
    default: return METHODS[s->method].step(s, mode, d, t, s->y, s->k1, h, y1, k_end, q);
    }
}
