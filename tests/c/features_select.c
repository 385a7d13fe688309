/*
 * tests/test_features_c.py compiles this to assembly: with a literal name and
 * -O2, fc_features_compute must fold to the one call (no strcmp left).
 */
#include "fc_features.h"

uint8_t pick(const float *x, float *out);
uint8_t pick(const float *x, float *out)
{ return fc_features_compute(FC_FEATURES_RGB_OVER_CLEAR_CLEAR, x, out); }
