/* A tiny clocked test model for the generic FMI layer's clock code (tests/test_fmi_layer.py). */
#ifndef CLOCKED_TEST_MODEL_DATA_H
#define CLOCKED_TEST_MODEL_DATA_H

typedef struct {
    double acc;      /* discrete state: sum of u over the committed ticks */
    double x;        /* continuous state: dx/dt = u_held */
    int evaluations; /* model_sample_evaluate calls (diagnostic) */
} ModelData;

#endif
