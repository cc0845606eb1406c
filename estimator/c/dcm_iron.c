/*
 * Online magnetometer iron learner, after Premerlani's offset cancellation: the Earth's field
 * is the same whichever way the body points, so two readings taken a turn apart tell the
 * iron that distorts them. Premerlani compares their magnitudes; here the gyro's rotation
 * between them is compared too, which gives three equations per pair instead of one and
 * needs no constant magnitude (a field stronger in one place than another, as indoors, does
 * not disturb it): only a field that changes between the two readings does.
 *
 * Model: a reading m is the body-axes field b distorted, m = W b + h. The correction
 * C = (I + D) (D symmetric and traceless: the field's scale is free, heading does not need
 * it) with c = C h makes C m - c a pure rotation of the field, so for a pair turned by dR
 * (anchor body axes to current body axes)
 *
 *     (I + D) m2 - c = dR ((I + D) m1 - c),
 *
 * linear in the 8 unknowns (5 of D, 3 of c), and Premerlani's |(I + D) m2 - c| =
 * |(I + D) m1 - c| beside it. Each pair adds its four equations to a least-squares system
 * whose old pairs fade over memory_s. What the motion has not excited (the offset along the
 * axis of a vehicle that only yaws, the soft iron unless it has turned about every axis) is
 * left at no correction, and a prior holds the rest where the data say little.
 */
#include "dcm_iron.h"

#include "dcm_rotation.h"

#define N DCM_IRON_UNKNOWNS
#define ROWS 4 /* equations per pair: the rotation's three, the magnitude's one */
/* The magnitude equation's weight beside the rotation's (each per equation): equal weight
 * did best on BROAD (1, 3, 10: mean total 2.62, 2.78, 3.15 deg, measured with pairs of 20
 * deg) and on the tumble. */
#define MAGNITUDE_WEIGHT DCM_REAL(1)
/* A pair spanning longer than this is not used: gyro drift and changes of the field over it
 * outweigh what it tells. */
#define MAX_PAIR_S 10.0
/* The correction is solved for at most this often: pairs come many a second in fast motion,
 * and one more adds little to the hundreds before it. */
#define SOLVE_INTERVAL_S 0.5
/* The gyro's turn is folded into the pair's rotation every this many radians at least. */
#define FOLD_RAD DCM_REAL(0.1)
/* The prior: no iron, with the spread of real installations (scaled units: fractions of the
 * field), soft iron a few percent, hard iron up to about the field itself. Its information
 * is the pairs' residual variance over the spread squared, so it weighs as much against
 * noisy pairs (a field varying in space, indoors) as against clean ones. */
#define SOFT_IRON_SPREAD2 DCM_REAL(0.0025) /* (5 %)^2 */
#define HARD_IRON_SPREAD2 DCM_REAL(0.25)   /* (50 %)^2 */
#define PRIOR_FLOOR_RATIO DCM_REAL(1e-6) /* of the mean information: positive definite before any residual */
/* A pair whose residual exceeds 3 times the RMS of recent ones (and 2 % of the field) saw a
 * field that changed between its readings: a disturbance, not iron. */
#define GATE2 DCM_REAL(9)
#define GATE_FLOOR2 DCM_REAL(0.0004)
/* A direction of the offset is learnt once turned about at least this fraction of the most
 * turned one; soft iron once every direction is. */
#define EXCITED DCM_REAL(0.2)
/* ... and once it holds the information of about three pairs turned 30 deg about axes
 * across it (2 (1 - cos 30 deg) = 0.27 each): one pair's gyro and field errors are no iron. */
#define MIN_INFO DCM_REAL(0.7)
/* No installation distorts the field's scale by half: a solution beyond is not iron. */
#define MAX_SOFT_IRON DCM_REAL(0.5)
/* Recent residuals: their mean square starts from what an uncorrected hard iron of half the
 * field leaves in a pair turned 30 deg (a quarter of the field), so that a first pair with a
 * glitch in it is gated like any other, and then follows each pair's by this fraction. */
#define RESIDUAL_WEIGHT DCM_REAL(0.05)
#define RESIDUAL_PRIOR DCM_REAL(0.0625)
/* The unknowns are scaled by a field of this size, the order of the Earth's (22-67 uT), so
 * that each is of order one; a fixed scale, which no glitch reading can set. */
#define SCALE_UT DCM_REAL(50)

void dcm_iron_reset(dcm_iron *iron)
{
    const dcm_iron zero = {0};
    *iron = zero;
    iron->residual_ms = RESIDUAL_PRIOR;
    iron->matrix[0][0] = iron->matrix[1][1] = iron->matrix[2][2] = DCM_REAL(1);
}

/* E_j v for the basis of symmetric traceless matrices: diag(1, 0, -1), diag(0, 1, -1), and
 * the off-diagonal pairs xy, xz, yz. */
static void basis_times(int j, const dcm_real v[3], dcm_real out[3])
{
    switch (j) {
    case 0: out[0] = v[0]; out[1] = DCM_REAL(0); out[2] = -v[2]; break;
    case 1: out[0] = DCM_REAL(0); out[1] = v[1]; out[2] = -v[2]; break;
    case 2: out[0] = v[1]; out[1] = v[0]; out[2] = DCM_REAL(0); break;
    case 3: out[0] = v[2]; out[1] = DCM_REAL(0); out[2] = v[0]; break;
    default: out[0] = DCM_REAL(0); out[1] = v[2]; out[2] = v[1]; break;
    }
}

/* out = T^T v: the anchor-axes vector v in the current body axes (R_now = R_anchor T). */
static void turned_back(const dcm_real T[][3], const dcm_real v[3], dcm_real out[3])
{
    for (int i = 0; i < 3; i++) {
        out[i] = T[0][i] * v[0] + T[1][i] * v[1] + T[2][i] * v[2];
    }
}

/* Solve (A + diag(prior)) x = b by Cholesky; false (x untouched) if it is not positive definite. */
static bool solve(const dcm_real A[N][N], const dcm_real prior[N], const dcm_real b[N], dcm_real x[N])
{
    dcm_real L[N][N], y[N];
    for (int i = 0; i < N; i++) {
        for (int j = 0; j <= i; j++) {
            dcm_real sum = A[i][j] + (i == j ? prior[i] : DCM_REAL(0));
            for (int k = 0; k < j; k++) {
                sum -= L[i][k] * L[j][k];
            }
            if (i == j) {
                if (!(sum > DCM_REAL(0))) {
                    return false;
                }
                L[i][i] = dcm_sqrt(sum);
            } else {
                L[i][j] = sum / L[j][j];
            }
        }
    }
    for (int i = 0; i < N; i++) {
        dcm_real sum = b[i];
        for (int k = 0; k < i; k++) {
            sum -= L[i][k] * y[k];
        }
        y[i] = sum / L[i][i];
    }
    dcm_real z[N];
    for (int i = N - 1; i >= 0; i--) {
        dcm_real sum = y[i];
        for (int k = i + 1; k < N; k++) {
            sum -= L[k][i] * z[k];
        }
        z[i] = sum / L[i][i];
    }
    if (!dcm_all_finite(z, N)) {
        return false;
    }
    for (int i = 0; i < N; i++) {
        x[i] = z[i];
    }
    return true;
}

static void set_anchor(dcm_iron *iron, double t_s, const dcm_real m_uT[3], const dcm_real f_m_s2[3])
{
    for (int i = 0; i < 3; i++) {
        iron->anchor_uT[i] = m_uT[i];
        iron->anchor_f_m_s2[i] = f_m_s2[i];
        iron->pending_turn_rad[i] = DCM_REAL(0);
        for (int j = 0; j < 3; j++) {
            iron->turned[i][j] = i == j ? DCM_REAL(1) : DCM_REAL(0);
        }
    }
    iron->turned_rad = DCM_REAL(0);
    iron->anchor_t_s = t_s;
    iron->have_anchor = true;
}

/* One pair's equations, scaled by the field so every unknown is of order one: J x = y. Rows
 * 0-2, the rotation: (I + D) m2 - c = dR ((I + D) m1 - c). Row 3, Premerlani's magnitude:
 * |(I + D) m2 - c| = |(I + D) m1 - c|, linearised about the current solution and divided by
 * the sum of the magnitudes (a residual in field units, as the rotation's). The magnitude
 * needs no gyro, the rotation no constant magnitude: where either assumption fails (gyro
 * scale errors, a field varying in space) the other holds the solution back. */
static void pair_equations(const dcm_iron *iron, const dcm_real m_uT[3], dcm_real J[ROWS][N], dcm_real y[ROWS])
{
    dcm_real m1[3], m2[3], e1[3], e2[3], turned[3];
    dcm_real inv_scale = DCM_REAL(1) / SCALE_UT;
    for (int i = 0; i < 3; i++) {
        m1[i] = iron->anchor_uT[i] * inv_scale;
        m2[i] = m_uT[i] * inv_scale;
    }
    /* u = (I + D) m - c at the current solution, for the magnitude row */
    dcm_real u1[3], u2[3];
    for (int i = 0; i < 3; i++) {
        u1[i] = dcm_dot3(iron->matrix[i], m1) - iron->solution[5 + i];
        u2[i] = dcm_dot3(iron->matrix[i], m2) - iron->solution[5 + i];
    }
    dcm_real n = dcm_norm3(u1) + dcm_norm3(u2);
    dcm_real w = n > DCM_REAL(0) ? MAGNITUDE_WEIGHT / n : DCM_REAL(0);
    dcm_real f = dcm_dot3(u2, u2) - dcm_dot3(u1, u1), predicted = DCM_REAL(0);
    for (int j = 0; j < 5; j++) {
        basis_times(j, m2, e2);
        basis_times(j, m1, e1);
        turned_back(iron->turned, e1, turned);
        for (int i = 0; i < 3; i++) {
            J[i][j] = e2[i] - turned[i];
        }
        J[3][j] = DCM_REAL(2) * w * (dcm_dot3(u2, e2) - dcm_dot3(u1, e1));
    }
    for (int k = 0; k < 3; k++) {
        for (int i = 0; i < 3; i++) {
            J[i][5 + k] = iron->turned[k][i] - (i == k ? DCM_REAL(1) : DCM_REAL(0));
        }
        J[3][5 + k] = DCM_REAL(2) * w * (u1[k] - u2[k]);
    }
    turned_back(iron->turned, m1, turned);
    for (int i = 0; i < 3; i++) {
        y[i] = turned[i] - m2[i];
    }
    for (int j = 0; j < N; j++) {
        predicted += J[3][j] * iron->solution[j];
    }
    y[3] = predicted - w * f;
}

static void take_solution(dcm_iron *iron)
{
    const dcm_real *d = iron->solution;
    dcm_real D[3][3] = {{d[0], d[2], d[3]}, {d[2], d[1], d[4]}, {d[3], d[4], -d[0] - d[1]}};
    for (int i = 0; i < 3; i++) {
        for (int j = 0; j < 3; j++) {
            iron->matrix[i][j] = (i == j ? DCM_REAL(1) : DCM_REAL(0)) + D[i][j];
        }
        iron->offset_uT[i] = d[5 + i] * SCALE_UT;
    }
}

/* Eigen-decomposition of a symmetric 3x3 matrix by cyclic Jacobi rotations: A = V diag(w) V^T,
 * the eigenvectors V's columns. */
static void symmetric_eigen3(const dcm_real A_in[3][3], dcm_real w[3], dcm_real V[3][3])
{
    static const int pairs[3][2] = {{0, 1}, {0, 2}, {1, 2}};
    dcm_real A[3][3];
    for (int i = 0; i < 3; i++) {
        for (int j = 0; j < 3; j++) {
            A[i][j] = A_in[i][j];
            V[i][j] = i == j ? DCM_REAL(1) : DCM_REAL(0);
        }
    }
    for (int sweep = 0; sweep < 12; sweep++) {
        dcm_real off = A[0][1] * A[0][1] + A[0][2] * A[0][2] + A[1][2] * A[1][2];
        dcm_real diag = A[0][0] * A[0][0] + A[1][1] * A[1][1] + A[2][2] * A[2][2];
        if (!(off > DCM_REAL(1e-12) * diag)) {
            break;
        }
        for (int r = 0; r < 3; r++) {
            int p = pairs[r][0], q = pairs[r][1];
            if (A[p][q] == DCM_REAL(0)) {
                continue;
            }
            /* the rotation (c, s) in the p-q plane that zeroes A[p][q] */
            dcm_real theta = (A[q][q] - A[p][p]) / (DCM_REAL(2) * A[p][q]);
            dcm_real t = DCM_REAL(1) / (dcm_fabs(theta) + dcm_sqrt(theta * theta + DCM_REAL(1)));
            t = theta < DCM_REAL(0) ? -t : t;
            dcm_real c = DCM_REAL(1) / dcm_sqrt(t * t + DCM_REAL(1)), sn = t * c;
            for (int k = 0; k < 3; k++) { /* A J, V J */
                dcm_real akp = A[k][p], akq = A[k][q], vkp = V[k][p], vkq = V[k][q];
                A[k][p] = c * akp - sn * akq;
                A[k][q] = sn * akp + c * akq;
                V[k][p] = c * vkp - sn * vkq;
                V[k][q] = sn * vkp + c * vkq;
            }
            for (int k = 0; k < 3; k++) { /* J^T (A J) */
                dcm_real apk = A[p][k], aqk = A[q][k];
                A[p][k] = c * apk - sn * aqk;
                A[q][k] = sn * apk + c * aqk;
            }
        }
    }
    for (int i = 0; i < 3; i++) {
        w[i] = A[i][i];
    }
}

/* The offset's block of the information, decomposed once per pair for both the count of its
 * learnt directions and the solve: eigenvalues w, their directions V (columns), the largest. */
typedef struct {
    dcm_real w[3], V[3][3], w_max;
} offset_information;

static offset_information offset_information_of(const dcm_iron *iron)
{
    dcm_real C[3][3];
    for (int i = 0; i < 3; i++) {
        for (int j = 0; j < 3; j++) {
            C[i][j] = iron->info[5 + i][5 + j];
        }
    }
    offset_information o;
    symmetric_eigen3((const dcm_real(*)[3])C, o.w, o.V);
    const dcm_real *w = o.w;
    o.w_max = w[0] > w[1] ? (w[0] > w[2] ? w[0] : w[2]) : (w[1] > w[2] ? w[1] : w[2]);
    return o;
}

/* A direction of the offset is learnt (see EXCITED and MIN_INFO). */
static bool learnt(dcm_real w, dcm_real w_max)
{
    return w >= EXCITED * w_max && w >= MIN_INFO;
}

/* How many of the offset's directions are learnt; they change only as a pair comes in. */
static uint8_t count_learnt(const offset_information *o)
{
    return (uint8_t)(learnt(o->w[0], o->w_max) + learnt(o->w[1], o->w_max) + learnt(o->w[2], o->w_max));
}

/* The offset's block of the information, sum over pairs of 2 (1 - cos turn) (I - n n^T) for
 * turn axes n, tells which directions the turns have excited: the offset along an axis the
 * body only turned about is not seen at all, and barely so where the axis wobbled (an
 * aircraft's turns, a multirotor's yaw spins), where gyro errors then outweigh it. So:
 * every eigenvalue at least EXCITED of the largest (and MIN_INFO): the whole model, hard
 * and soft iron. Otherwise (or should that system fail) the soft iron is held where it was
 * (with one axis turned about, the readings lie on a circle, which many ellipsoids pass
 * through) and the offset is solved for along the excited directions only, given it; along
 * the others it too is held. Nothing learnt is dropped when the motion changes. Returns
 * false when nothing could be solved for. */
static bool solve_excited(const dcm_iron *iron, const offset_information *o, dcm_real x[N], bool *soft)
{
    const dcm_real *w = o->w, w_max = o->w_max;
    const dcm_real(*V)[3] = o->V;
    dcm_real w_min = w[0] < w[1] ? (w[0] < w[2] ? w[0] : w[2]) : (w[1] < w[2] ? w[1] : w[2]);
    /* The prior's floor follows the information's scale: a fixed one would vanish in float. */
    dcm_real trace = DCM_REAL(0);
    for (int j = 0; j < N; j++) {
        trace += iron->info[j][j];
    }
    dcm_real floor = PRIOR_FLOOR_RATIO * trace / (dcm_real)N + DCM_REAL(1e-30);
    dcm_real prior[N];
    for (int j = 0; j < N; j++) {
        prior[j] = iron->residual_ms / (j < 5 ? SOFT_IRON_SPREAD2 : HARD_IRON_SPREAD2) + floor;
    }
    *soft = learnt(w_min, w_max);
    if (*soft && solve((const dcm_real(*)[N])iron->info, prior, iron->rhs, x)) {
        return true;
    }
    *soft = iron->soft_applied;
    /* b = rhs_c - info_cD d: the offset's equations with the soft iron held */
    dcm_real b[3];
    for (int i = 0; i < 3; i++) {
        b[i] = iron->rhs[5 + i];
        for (int j = 0; j < 5; j++) {
            b[i] -= iron->info[5 + i][j] * iron->solution[j];
        }
    }
    for (int j = 0; j < N; j++) {
        x[j] = iron->solution[j];
    }
    for (int k = 0; k < 3; k++) {
        if (!learnt(w[k], w_max)) {
            continue;
        }
        dcm_real held = V[0][k] * x[5] + V[1][k] * x[6] + V[2][k] * x[7];
        dcm_real along = (V[0][k] * b[0] + V[1][k] * b[1] + V[2][k] * b[2]) / (w[k] + prior[5]);
        for (int i = 0; i < 3; i++) {
            x[5 + i] += (along - held) * V[i][k];
        }
    }
    return dcm_all_finite(x, N);
}

/* The accelerometer's witness of the gyro's turn: the specific force turns with the body up
 * to the change of the vehicle's acceleration a (earth axes) between the readings,
 * f2 - dR f1 = R2^T (a2 - a1). A gyro that claims a turn the body did not make (a clipped or
 * glitching gyro, at rest above all) leaves gravity's share unturned: |f2 - dR f1| up to
 * 2 g sin(turn / 2). Half of that is allowed, plus twice the departure of |f| from g, which
 * grows with the acceleration a turn or a manoeuvre carries. */
static bool accelerometer_agrees(const dcm_iron *iron, const dcm_real f_m_s2[3], dcm_real gravity_m_s2, dcm_real cos_turn)
{
    dcm_real turned[3], e[3];
    turned_back(iron->turned, iron->anchor_f_m_s2, turned);
    for (int i = 0; i < 3; i++) {
        e[i] = f_m_s2[i] - turned[i];
    }
    dcm_real half_turn_sin = dcm_sqrt(DCM_REAL(0.5) * (DCM_REAL(1) - cos_turn)); /* sin(turn / 2) */
    dcm_real dev1 = dcm_fabs(dcm_norm3(iron->anchor_f_m_s2) - gravity_m_s2);
    dcm_real dev2 = dcm_fabs(dcm_norm3(f_m_s2) - gravity_m_s2);
    dcm_real allowed = gravity_m_s2 * half_turn_sin + DCM_REAL(2) * (dev1 > dev2 ? dev1 : dev2);
    return dcm_dot3(e, e) <= allowed * allowed;
}

void dcm_iron_observe(dcm_iron *iron, double t_s, const dcm_real m_uT[3], const dcm_real f_m_s2[3], dcm_real gravity_m_s2,
                      dcm_real memory_s, dcm_real min_turn_rad)
{
    if (!(memory_s > DCM_REAL(0))) {
        return;
    }
    double span_s = t_s - iron->anchor_t_s;
    if (!iron->have_anchor || !(span_s > 0.0) || span_s > MAX_PAIR_S) {
        set_anchor(iron, t_s, m_uT, f_m_s2);
        return;
    }
    /* The gyro's turn since the last fold is summed as a vector (exact for a fixed axis, off
     * by at most half its square otherwise: 0.3 deg at FOLD_RAD) and folded into the pair's
     * rotation only once it is FOLD_RAD long or could complete the pair, as the turned angle
     * grows by no more than its length. Most readings then cost a dot product. */
    const dcm_real *p = iron->pending_turn_rad;
    dcm_real pending2 = dcm_dot3(p, p), short_of = min_turn_rad - iron->turned_rad;
    if (pending2 < FOLD_RAD * FOLD_RAD && short_of > DCM_REAL(0) && pending2 < short_of * short_of) {
        return;
    }
    dcm_rotate_body(iron->turned, p);
    iron->pending_turn_rad[0] = iron->pending_turn_rad[1] = iron->pending_turn_rad[2] = DCM_REAL(0);
    dcm_real cos_turn = DCM_REAL(0.5) * (iron->turned[0][0] + iron->turned[1][1] + iron->turned[2][2] - DCM_REAL(1));
    cos_turn = cos_turn > DCM_REAL(1) ? DCM_REAL(1) : cos_turn < DCM_REAL(-1) ? DCM_REAL(-1) : cos_turn;
    iron->turned_rad = dcm_acos(cos_turn);
    if (iron->turned_rad < min_turn_rad) {
        return; /* not turned far enough yet to tell iron from noise */
    }
    if (!accelerometer_agrees(iron, f_m_s2, gravity_m_s2, cos_turn)) {
        set_anchor(iron, t_s, m_uT, f_m_s2);
        iron->rejected_pairs++;
        return;
    }
    dcm_real J[ROWS][N], y[ROWS], r2 = DCM_REAL(0);
    pair_equations(iron, m_uT, J, y);
    for (int i = 0; i < ROWS; i++) {
        dcm_real r = -y[i];
        for (int j = 0; j < N; j++) {
            r += J[i][j] * iron->solution[j];
        }
        r2 += r * r;
    }
    set_anchor(iron, t_s, m_uT, f_m_s2);
    if (!isfinite(r2)) {
        iron->rejected_pairs++; /* nothing to learn, and nothing for the residuals' mean square */
        return;
    }
    bool disturbed = r2 > GATE2 * iron->residual_ms && r2 > GATE_FLOOR2;
    /* The residuals' mean square follows each pair. The first accepted pairs replace the
     * prior fast (weight 2 / (pairs + 2): after n of them its share is 2 / ((n + 1) (n + 2))),
     * so that clean data tighten the gate within a few pairs; later ones follow by
     * RESIDUAL_WEIGHT. A refused pair counts at the gate, a fifth as much: a lasting change
     * (the iron itself changed) opens the gate after some tens of pairs, a burst of bad ones
     * (a clipped gyro) does not. */
    dcm_real weight = DCM_REAL(2) / (dcm_real)(iron->pairs + 2);
    weight = weight < RESIDUAL_WEIGHT ? RESIDUAL_WEIGHT : weight;
    if (disturbed) {
        iron->residual_ms += DCM_REAL(0.2) * RESIDUAL_WEIGHT * (GATE2 - DCM_REAL(1)) * iron->residual_ms;
        iron->rejected_pairs++;
        return;
    }
    iron->residual_ms += weight * (r2 - iron->residual_ms);
    /* Older pairs fade: weight memory / (memory + span) per pair, about exp(-span / memory). */
    dcm_real fade = memory_s / (memory_s + (dcm_real)span_s);
    for (int a = 0; a < N; a++) {
        dcm_real rhs = DCM_REAL(0);
        for (int i = 0; i < ROWS; i++) {
            rhs += J[i][a] * y[i];
        }
        iron->rhs[a] = fade * iron->rhs[a] + rhs;
        for (int b = 0; b <= a; b++) { /* symmetric: the lower triangle, mirrored */
            dcm_real info = DCM_REAL(0);
            for (int i = 0; i < ROWS; i++) {
                info += J[i][a] * J[i][b];
            }
            iron->info[a][b] = iron->info[b][a] = fade * iron->info[a][b] + info;
        }
    }
    iron->pairs++;
    offset_information o = offset_information_of(iron);
    iron->learnt_directions = count_learnt(&o);
    /* the first pair is always solved for; from the second on, solved_t_s holds */
    if (iron->pairs > 1 && t_s >= iron->solved_t_s && t_s - iron->solved_t_s < SOLVE_INTERVAL_S) {
        return;
    }
    iron->solved_t_s = t_s;
    dcm_real x[N];
    bool soft;
    if (!solve_excited(iron, &o, x, &soft)) {
        return;
    }
    for (int j = 0; j < 5; j++) {
        if (!(dcm_fabs(x[j]) <= MAX_SOFT_IRON)) {
            return;
        }
    }
    for (int j = 0; j < N; j++) {
        iron->solution[j] = x[j];
    }
    iron->soft_applied = soft;
    take_solution(iron);
}

int dcm_iron_learnt_directions(const dcm_iron *iron)
{
    return iron->learnt_directions;
}

void dcm_iron_correct(const dcm_iron *iron, const dcm_real m_uT[3], dcm_real corrected_uT[3])
{
    if (!iron->soft_applied) { /* the matrix is the identity */
        for (int i = 0; i < 3; i++) {
            corrected_uT[i] = m_uT[i] - iron->offset_uT[i];
        }
        return;
    }
    for (int i = 0; i < 3; i++) {
        corrected_uT[i] = dcm_dot3(iron->matrix[i], m_uT) - iron->offset_uT[i];
    }
}

void dcm_iron_hard_iron(const dcm_iron *iron, dcm_real hard_iron_uT[3])
{
    /* matrix^-1 offset by the adjugate: rows of the inverse are cross products of columns. */
    const dcm_real(*M)[3] = iron->matrix;
    dcm_real c0[3] = {M[0][0], M[1][0], M[2][0]}, c1[3] = {M[0][1], M[1][1], M[2][1]}, c2[3] = {M[0][2], M[1][2], M[2][2]};
    dcm_real r0[3], r1[3], r2[3];
    dcm_cross3(c1, c2, r0);
    dcm_cross3(c2, c0, r1);
    dcm_cross3(c0, c1, r2);
    dcm_real det = dcm_dot3(c0, r0);
    if (!(dcm_fabs(det) > DCM_REAL(1e-6))) {
        hard_iron_uT[0] = hard_iron_uT[1] = hard_iron_uT[2] = DCM_REAL(0);
        return;
    }
    hard_iron_uT[0] = dcm_dot3(r0, iron->offset_uT) / det;
    hard_iron_uT[1] = dcm_dot3(r1, iron->offset_uT) / det;
    hard_iron_uT[2] = dcm_dot3(r2, iron->offset_uT) / det;
}

dcm_real dcm_iron_residual_uT(const dcm_iron *iron)
{
    return dcm_sqrt(iron->residual_ms) * SCALE_UT;
}

void dcm_iron_soft_iron(const dcm_iron *iron, dcm_real *matrix)
{
    for (int i = 0; i < 3; i++) {
        for (int j = 0; j < 3; j++) {
            matrix[3 * i + j] = iron->matrix[i][j];
        }
    }
}
