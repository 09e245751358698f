/*
 * state_blob_driver.c -- run an FMI 3.0 Co-Simulation FMU binary a few steps, serialize its FMU
 * state and write the blob to a file (tests/test_fmu_hardening.py runs it under valgrind: every
 * byte written must be initialised).
 *
 *   state_blob_driver BINARY.so TOKEN OUT.bin
 */
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>

#include "fmi3FunctionTypes.h"

static void logger(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category,
                   fmi3String message) {
    (void)env;
    (void)category;
    fprintf(stderr, "[%d] %s\n", (int)status, message);
}

#define LOAD(type, name)                                                   \
    type name = (type)dlsym(lib, #name);                                   \
    if (!name) {                                                           \
        fprintf(stderr, "missing %s\n", #name);                            \
        return 2;                                                          \
    }

int main(int argc, char **argv) {
    if (argc != 4) {
        fprintf(stderr, "usage: %s BINARY.so TOKEN OUT.bin\n", argv[0]);
        return 2;
    }
    void *lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!lib) {
        fprintf(stderr, "dlopen: %s\n", dlerror());
        return 2;
    }
    LOAD(fmi3InstantiateCoSimulationTYPE *, fmi3InstantiateCoSimulation)
    LOAD(fmi3EnterInitializationModeTYPE *, fmi3EnterInitializationMode)
    LOAD(fmi3ExitInitializationModeTYPE *, fmi3ExitInitializationMode)
    LOAD(fmi3DoStepTYPE *, fmi3DoStep)
    LOAD(fmi3GetFMUStateTYPE *, fmi3GetFMUState)
    LOAD(fmi3SerializedFMUStateSizeTYPE *, fmi3SerializedFMUStateSize)
    LOAD(fmi3SerializeFMUStateTYPE *, fmi3SerializeFMUState)
    LOAD(fmi3FreeFMUStateTYPE *, fmi3FreeFMUState)
    LOAD(fmi3FreeInstanceTYPE *, fmi3FreeInstance)

    fmi3Instance inst = fmi3InstantiateCoSimulation("driver", argv[2], NULL, fmi3False,
                                                    fmi3False, fmi3False, fmi3False, NULL, 0,
                                                    NULL, logger, NULL);
    if (!inst) return 3;
    if (fmi3EnterInitializationMode(inst, fmi3False, 0.0, 0.0, fmi3False, 0.0) != fmi3OK) return 4;
    if (fmi3ExitInitializationMode(inst) != fmi3OK) return 4;
    for (int k = 0; k < 3; k++) {
        fmi3Boolean event, terminate, early;
        fmi3Float64 last;
        if (fmi3DoStep(inst, 0.01 * k, 0.01, fmi3True, &event, &terminate, &early, &last) > fmi3Warning)
            return 5;
    }
    fmi3FMUState state = NULL;
    size_t size = 0;
    if (fmi3GetFMUState(inst, &state) != fmi3OK) return 6;
    if (fmi3SerializedFMUStateSize(inst, state, &size) != fmi3OK) return 6;
    fmi3Byte *buf = (fmi3Byte *)malloc(size);
    if (!buf) return 7;
    if (fmi3SerializeFMUState(inst, state, buf, size) != fmi3OK) return 6;
    FILE *out = fopen(argv[3], "wb");
    if (!out) return 8;
    fwrite(buf, 1, size, out); /* valgrind: "points to uninitialised byte(s)" if any */
    fclose(out);
    free(buf);
    fmi3FreeFMUState(inst, &state);
    fmi3FreeInstance(inst);
    dlclose(lib);
    return 0;
}
