/*
 * The feature definitions' functions in floorcal.classify.features.FEATURE_SETS
 * order, for the tests' feature drivers (host and AVR): the drivers print each
 * set's features in this order. tests/test_feature_names.py checks the order.
 */
#ifndef TESTS_FEATURE_FUNCTIONS_H
#define TESTS_FEATURE_FUNCTIONS_H

#include <stdint.h>
#include "fc_features.h"

typedef uint8_t (*fn_t)(const float *, float *);
static const fn_t fns[] = {
    fc_features_rgb, fc_features_rgbc, fc_features_rgb_over_clear,
    fc_features_chromaticity, fc_features_rgb_over_clear_clear,
    fc_features_rgb_over_clear_logclear};
#define N_DEFINITIONS (sizeof fns / sizeof fns[0])

#endif /* TESTS_FEATURE_FUNCTIONS_H */
