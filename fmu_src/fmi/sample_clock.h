/*
 * sample_clock.h -- the sample-clock scheduler (sample_clock.c) as fmu_core.c sees it. Only for
 * a clocked FMU (MODEL_HAS_CLOCK); the state it keeps is InstanceState's tick, sample_pending and
 * sample_evaluated (fmu.h), so FMU state snapshots capture it.
 */
#ifndef ROBOTFMU_SAMPLE_CLOCK_H
#define ROBOTFMU_SAMPLE_CLOCK_H

#include "fmu_core.h"

#if MODEL_HAS_CLOCK
/* End of Initialization Mode: check T_s (false, logged, if outside its range), tick 0 pending
 * under internal sampling, none in event mode. */
bool sample_clock_start(Instance *inst, const char *fn);
/* model_sample_evaluate for the pending tick unless already evaluated for the current inputs. */
Status sample_clock_evaluate(Instance *inst);
/* Evaluate if needed and commit the pending tick (model_sample_commit); the next tick follows. */
Status sample_clock_commit(Instance *inst);
/* The clocked part of doStep(t, h) after the layer's argument checks: every tick in (t, t + h)
 * (internal sampling) or an early return at the next tick (event mode), then the step to t + h
 * (not on an early return: *early_return is set and *last_successful_time is the tick). */
Status sample_clock_do_step(Instance *inst, const char *fn, double t, double h, bool *event_needed,
                            bool *early_return, double *last_successful_time);
/* fmi3SetClock in Event Mode: values[i] true activates the tick at the current time, false
 * drops an uncommitted tick. */
Status sample_clock_set(Instance *inst, const char *fn, const bool *values, size_t n);
#endif

#endif /* ROBOTFMU_SAMPLE_CLOCK_H */
