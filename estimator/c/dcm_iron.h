/*
 * Online magnetometer iron learner: hard iron (an offset) and soft iron (a symmetric scale),
 * from pairs of readings and the rotation the gyro measured between them. Internal to the
 * estimator: the state lives in dcm_state (dcm_iron, dcm.h), these functions run it.
 */
#ifndef DCM_IRON_H
#define DCM_IRON_H

#include "dcm.h"

/* Forget every pair and start from no correction (the matrix the identity). */
void dcm_iron_reset(dcm_iron *iron);

/* The gyro's rotation (rad, body axes, bias removed) over one IMU interval. Called per IMU
 * sample: a sum only, folded into the pair's rotation at the next reading. */
static inline void dcm_iron_turn(dcm_iron *iron, const dcm_real dtheta_rad[3])
{
    if (iron->have_anchor) {
        iron->pending_turn_rad[0] += dtheta_rad[0];
        iron->pending_turn_rad[1] += dtheta_rad[1];
        iron->pending_turn_rad[2] += dtheta_rad[2];
    }
}

/* The motion since the last reading is unknown (an IMU gap): the next reading starts a pair. */
static inline void dcm_iron_lose_anchor(dcm_iron *iron)
{
    iron->have_anchor = false;
}

/* One reading m_uT (as the settings' calibration left it) at t_s, with the latest specific
 * force f_m_s2 (gravity_m_s2 its magnitude at rest). Pairs it with the anchor once the body
 * has turned by min_turn_rad since, updates the correction, and makes it the anchor.
 * memory_s: how long a pair keeps its weight (0: nothing is learnt). */
void dcm_iron_observe(dcm_iron *iron, double t_s, const dcm_real m_uT[3], const dcm_real f_m_s2[3], dcm_real gravity_m_s2,
                      dcm_real memory_s, dcm_real min_turn_rad);

/* How many directions of the offset the pairs so far have learnt (0-3): a vehicle that turns
 * about one axis learns the two across it, which are what its heading depends on. Old pairs
 * fade, and with them what was learnt. */
int dcm_iron_learnt_directions(const dcm_iron *iron);

/* corrected = matrix m - offset: the field with hard and soft iron taken off. */
void dcm_iron_correct(const dcm_iron *iron, const dcm_real m_uT[3], dcm_real corrected_uT[3]);

/* The learnt hard iron, the ellipsoid's centre in the axes of the readings given
 * (matrix^-1 offset), and the soft-iron correction matrix (9 values, row-major). */
void dcm_iron_hard_iron(const dcm_iron *iron, dcm_real hard_iron_uT[3]);
void dcm_iron_soft_iron(const dcm_iron *iron, dcm_real *matrix);

/* RMS of the recent pairs' residuals (uT): what the gate compares each new pair with. */
dcm_real dcm_iron_residual_uT(const dcm_iron *iron);

#endif /* DCM_IRON_H */
