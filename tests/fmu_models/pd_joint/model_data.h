/* Independent-joint PD test controller (tests/fmu_models/pd_joint): no private state. */
#ifndef PD_JOINT_MODEL_DATA_H
#define PD_JOINT_MODEL_DATA_H

typedef struct {
    int evaluations; /* model_sample_evaluate calls (diagnostic) */
} ModelData;

#endif
