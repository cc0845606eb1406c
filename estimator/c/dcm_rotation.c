#include "dcm_rotation.h"

/* How far a row's squared length may be from 1 before the Taylor step 0.5 (3 - s) is no
 * longer accurate: its residual is 3/8 (1 - s)^2, i.e. below 4e-7 here, and the next step
 * squares it again. */
#define RENORM_TAYLOR_LIMIT DCM_REAL(1e-3)
/* Beyond this (row length or X.Y error) the matrix is no longer a rotation worth repairing. */
#define RENORM_BROKEN_LIMIT DCM_REAL(0.5)
/* Below this rotation angle the sin/cos ratios of Rodrigues' formula come from their series,
 * truncated after the theta^10 terms: the first omitted ones, theta^12 / 13! and theta^12 / 14!,
 * are under 1e-16 (0.3 rad in one sample is 4900 deg/s at 286 Hz), so libm's sine is never
 * called at the rates real gyros measure. */
#define SMALL_ANGLE_RAD DCM_REAL(0.3)
/* cos(pitch)^2 below which the ZYX angles are treated as gimbal-locked. */
#ifdef DCM_SINGLE_PRECISION
#define GIMBAL_LOCK_COS2 DCM_REAL(1e-10)
#else
#define GIMBAL_LOCK_COS2 DCM_REAL(1e-20)
#endif

void dcm_rotate_body(dcm_real R[][3], const dcm_real dtheta_rad[3])
{
    /* Rodrigues: exp([w]x) = I + a [w]x + b [w]x^2 with a = sin(t)/t, b = (1 - cos t)/t^2 for
     * t = |w|. The first-order step I + [w]x of the note loses accuracy as t grows; this does
     * not, whatever the rate. b is written 2 sin^2(t/2)/t^2 to avoid cancellation. */
    dcm_real wx = dtheta_rad[0], wy = dtheta_rad[1], wz = dtheta_rad[2];
    dcm_real t2 = wx * wx + wy * wy + wz * wz;
    dcm_real a, b;
    if (t2 < SMALL_ANGLE_RAD * SMALL_ANGLE_RAD) {
        /* sin t / t = sum (-t^2)^k / (2k + 1)!, (1 - cos t) / t^2 = sum (-t^2)^k / (2k + 2)!. */
        a = DCM_REAL(1) -
            t2 * (DCM_REAL(1.0 / 6) -
                  t2 * (DCM_REAL(1.0 / 120) -
                        t2 * (DCM_REAL(1.0 / 5040) - t2 * (DCM_REAL(1.0 / 362880) - t2 * DCM_REAL(1.0 / 39916800)))));
        b = DCM_REAL(0.5) -
            t2 * (DCM_REAL(1.0 / 24) -
                  t2 * (DCM_REAL(1.0 / 720) -
                        t2 * (DCM_REAL(1.0 / 40320) - t2 * (DCM_REAL(1.0 / 3628800) - t2 * DCM_REAL(1.0 / 479001600)))));
    } else {
        dcm_real t = dcm_sqrt(t2);
        dcm_real s = dcm_sin(DCM_REAL(0.5) * t) / (DCM_REAL(0.5) * t);
        a = dcm_sin(t) / t;
        b = DCM_REAL(0.5) * s * s;
    }
    /* E = I + a W + b W^2, with W^2 = w w^T - t^2 I. */
    dcm_real E[3][3] = {
        {DCM_REAL(1) + b * (wx * wx - t2), -a * wz + b * wx * wy, a * wy + b * wx * wz},
        {a * wz + b * wx * wy, DCM_REAL(1) + b * (wy * wy - t2), -a * wx + b * wy * wz},
        {-a * wy + b * wx * wz, a * wx + b * wy * wz, DCM_REAL(1) + b * (wz * wz - t2)},
    };
    for (int i = 0; i < 3; i++) {
        dcm_real r0 = R[i][0], r1 = R[i][1], r2 = R[i][2];
        for (int j = 0; j < 3; j++) {
            R[i][j] = r0 * E[0][j] + r1 * E[1][j] + r2 * E[2][j];
        }
    }
}

void dcm_rotate_earth_z(dcm_real R[][3], dcm_real angle_rad)
{
    dcm_real c = dcm_cos(angle_rad), s = dcm_sin(angle_rad);
    for (int j = 0; j < 3; j++) {
        dcm_real north = R[0][j], east = R[1][j];
        R[0][j] = c * north - s * east;
        R[1][j] = s * north + c * east;
    }
}

/* The factor that brings a row of squared length s to unit length: the Taylor step, or the
 * exact 1/sqrt(s) where the Taylor step would not be accurate (*exact is then set). */
static dcm_real unit_factor(dcm_real s, bool *exact)
{
    if (dcm_fabs(DCM_REAL(1) - s) > RENORM_TAYLOR_LIMIT) {
        *exact = true;
        return DCM_REAL(1) / dcm_sqrt(s);
    }
    return DCM_REAL(0.5) * (DCM_REAL(3) - s);
}

dcm_renorm_result dcm_renormalise(dcm_real R[][3])
{
    /* One test for all nine: a NaN or an infinity anywhere makes the sum non-finite (the
     * entries of a DCM are far from overflowing it). */
    const dcm_real *r = &R[0][0];
    if (!isfinite(r[0] + r[1] + r[2] + r[3] + r[4] + r[5] + r[6] + r[7] + r[8])) {
        return DCM_RENORM_BROKEN;
    }
    dcm_real *X = R[0], *Y = R[1];
    dcm_real error = dcm_dot3(X, Y);
    dcm_real sx = dcm_dot3(X, X), sy = dcm_dot3(Y, Y);
    if (dcm_fabs(error) > RENORM_BROKEN_LIMIT || dcm_fabs(DCM_REAL(1) - sx) > RENORM_BROKEN_LIMIT ||
        dcm_fabs(DCM_REAL(1) - sy) > RENORM_BROKEN_LIMIT) {
        return DCM_RENORM_BROKEN;
    }
    /* Each of X and Y takes half the blame for their non-orthogonality: Xo = X - h Y and
     * Yo = Y - h X. Z = Xo x Yo is whatever completes a right-handed frame. Their squared
     * lengths follow from sx, sy and the error alone (|Z|^2 by Lagrange's identity), so the
     * three factors are found while the rows are formed, not after. */
    dcm_real half = DCM_REAL(0.5) * error, half2 = half * half, error2 = error * error;
    dcm_real sxo = sx - error2 + half2 * sy, syo = sy - error2 + half2 * sx;
    dcm_real cross_o = error - half * (sx + sy) + half2 * error;
    bool exact = false;
    dcm_real kx = unit_factor(sxo, &exact), ky = unit_factor(syo, &exact);
    dcm_real kz = unit_factor(sxo * syo - cross_o * cross_o, &exact);
    dcm_real Xo[3] = {X[0] - half * Y[0], X[1] - half * Y[1], X[2] - half * Y[2]};
    dcm_real Yo[3] = {Y[0] - half * X[0], Y[1] - half * X[1], Y[2] - half * X[2]};
    dcm_cross3(Xo, Yo, R[2]);
    for (int j = 0; j < 3; j++) {
        X[j] = kx * Xo[j];
        Y[j] = ky * Yo[j];
        R[2][j] *= kz;
    }
    return exact ? DCM_RENORM_EXACT : DCM_RENORM_TAYLOR;
}

void dcm_from_euler(dcm_real roll_rad, dcm_real pitch_rad, dcm_real yaw_rad, dcm_real R[][3])
{
    dcm_real cr = dcm_cos(roll_rad), sr = dcm_sin(roll_rad);
    dcm_real cp = dcm_cos(pitch_rad), sp = dcm_sin(pitch_rad);
    dcm_real cy = dcm_cos(yaw_rad), sy = dcm_sin(yaw_rad);
    R[0][0] = cy * cp;
    R[0][1] = cy * sp * sr - sy * cr;
    R[0][2] = cy * sp * cr + sy * sr;
    R[1][0] = sy * cp;
    R[1][1] = sy * sp * sr + cy * cr;
    R[1][2] = sy * sp * cr - cy * sr;
    R[2][0] = -sp;
    R[2][1] = cp * sr;
    R[2][2] = cp * cr;
}

/* atan2 to within a few ulp, about three times faster than a libm's (the Euler outputs of
 * every replayed sample need three), in either precision. With t = min/max of |y|, |x| in
 * [0, 1] and c = k/8 the nearest eighth, atan t = atan c + atan u with u = (t - c) / (1 + t c),
 * |u| < 1/16, whose series to u^11 leaves under 2e-17. */
static const dcm_real ATAN_EIGHTHS[9] = {
    DCM_REAL(0), DCM_REAL(0.12435499454676144), DCM_REAL(0.24497866312686414), DCM_REAL(0.35877067027057225),
    DCM_REAL(0.46364760900080609), DCM_REAL(0.55859931534356244), DCM_REAL(0.64350110879328437),
    DCM_REAL(0.71882999962162453), DCM_REAL(0.78539816339744828),
};

static dcm_real euler_atan2(dcm_real y, dcm_real x)
{
    dcm_real ay = dcm_fabs(y), ax = dcm_fabs(x);
    dcm_real hi = ay > ax ? ay : ax, lo = ay > ax ? ax : ay;
    if (!(hi > DCM_REAL(0))) {
        return DCM_REAL(0);
    }
    dcm_real t = lo / hi;
    int k = (int)(t * DCM_REAL(8) + DCM_REAL(0.5));
    dcm_real c = DCM_REAL(0.125) * (dcm_real)k;
    dcm_real u = (lo - c * hi) / (hi + c * lo);
    dcm_real u2 = u * u;
    dcm_real series =
        u * (DCM_REAL(1) -
             u2 * (DCM_REAL(1.0 / 3) -
                   u2 * (DCM_REAL(1.0 / 5) - u2 * (DCM_REAL(1.0 / 7) - u2 * (DCM_REAL(1.0 / 9) - u2 * DCM_REAL(1.0 / 11))))));
    dcm_real a = ATAN_EIGHTHS[k] + series;
    if (ay > ax) {
        a = DCM_REAL(1.5707963267948966) - a;
    }
    if (x < DCM_REAL(0)) {
        a = DCM_REAL(3.141592653589793) - a;
    }
    return y < DCM_REAL(0) ? -a : a;
}

void dcm_to_euler(const dcm_real R[][3], dcm_real rpy_rad[3])
{
    /* Pitch from atan2 of sin and cos rather than asin(-R20): exact at +-90 deg, where asin's
     * argument can exceed 1 by rounding and its slope is infinite. */
    dcm_real cos2 = R[0][0] * R[0][0] + R[1][0] * R[1][0];
    rpy_rad[1] = euler_atan2(-R[2][0], dcm_sqrt(cos2));
    if (cos2 > GIMBAL_LOCK_COS2) {
        rpy_rad[0] = euler_atan2(R[2][1], R[2][2]);
        rpy_rad[2] = euler_atan2(R[1][0], R[0][0]);
    } else {
        /* Only roll -+ yaw is defined; give it all to yaw (roll = 0 makes R01 = -sin yaw and
         * R11 = cos yaw at both +90 and -90 deg). */
        rpy_rad[0] = DCM_REAL(0);
        rpy_rad[2] = euler_atan2(-R[0][1], R[1][1]);
    }
}

void dcm_to_quaternion(const dcm_real R[][3], dcm_real q_wxyz[4])
{
    /* Shepperd: divide by the largest of the four candidate components for accuracy. */
    dcm_real tr = R[0][0] + R[1][1] + R[2][2];
    dcm_real w, x, y, z;
    if (tr >= R[0][0] && tr >= R[1][1] && tr >= R[2][2]) {
        dcm_real r = dcm_sqrt(DCM_REAL(1) + tr), k = DCM_REAL(0.5) / r;
        w = DCM_REAL(0.5) * r;
        x = (R[2][1] - R[1][2]) * k;
        y = (R[0][2] - R[2][0]) * k;
        z = (R[1][0] - R[0][1]) * k;
    } else if (R[0][0] >= R[1][1] && R[0][0] >= R[2][2]) {
        dcm_real r = dcm_sqrt(DCM_REAL(1) + R[0][0] - R[1][1] - R[2][2]), k = DCM_REAL(0.5) / r;
        w = (R[2][1] - R[1][2]) * k;
        x = DCM_REAL(0.5) * r;
        y = (R[0][1] + R[1][0]) * k;
        z = (R[0][2] + R[2][0]) * k;
    } else if (R[1][1] >= R[2][2]) {
        dcm_real r = dcm_sqrt(DCM_REAL(1) + R[1][1] - R[0][0] - R[2][2]), k = DCM_REAL(0.5) / r;
        w = (R[0][2] - R[2][0]) * k;
        x = (R[0][1] + R[1][0]) * k;
        y = DCM_REAL(0.5) * r;
        z = (R[1][2] + R[2][1]) * k;
    } else {
        dcm_real r = dcm_sqrt(DCM_REAL(1) + R[2][2] - R[0][0] - R[1][1]), k = DCM_REAL(0.5) / r;
        w = (R[1][0] - R[0][1]) * k;
        x = (R[0][2] + R[2][0]) * k;
        y = (R[1][2] + R[2][1]) * k;
        z = DCM_REAL(0.5) * r;
    }
    /* R is orthonormal to rounding (renormalised every step), so the quaternion is unit to
     * rounding as well: only the sign is chosen, w >= 0. */
    dcm_real sign = w < DCM_REAL(0) ? DCM_REAL(-1) : DCM_REAL(1);
    q_wxyz[0] = w * sign;
    q_wxyz[1] = x * sign;
    q_wxyz[2] = y * sign;
    q_wxyz[3] = z * sign;
}
