/*
 * fmu_state.c -- FMU state snapshots (fmi*GetFMUState / SetFMUState / FreeFMUState) and their
 * serialization, for every FMU of the project and both FMI versions.
 *
 * Snapshots. A snapshot is a heap copy of InstanceState. Each instance keeps a registry of the
 * snapshots it made (GetFMUState, DeserializeFMUState); Set, Free, SerializedSize and Serialize
 * accept only a pointer found in that registry -- compared, never dereferenced before -- so a
 * state of the other FMU, of another instance or a stray pointer is refused with a message and
 * changes nothing. fmu_free frees the snapshots still registered.
 *
 * Serialized state (little-endian, no struct is copied as bytes, so no padding is written):
 *
 *   header   "RFMUSTAT"                       8 bytes
 *            layout version (FMU_STATE_LAYOUT) u32
 *            FMI version (2 or 3)              u32
 *            flags (bit 0: eventModeUsed)      u32
 *            length, model identifier          u32, bytes
 *            length, instantiation token       u32, bytes
 *            payload size                      u64
 *            CRC-32 of the payload             u32 (IEEE 802.3, reflected 0xEDB88320, = zlib's)
 *   payload  mode u32, time f64, start time f64, tick i64, sample_pending u8,
 *            values[1 .. N_VARS-1] f64 (values[0] is the time),
 *            the model's fields MODEL_STATE_FIELDS in order (f64, u8 bool, i32).
 *
 * Only what varies is stored. Everything derived -- the model data derived from parameters
 * (robot parameters, C(z), integrator options, T_s in use), the plant's outputs, the flags that
 * say whether outputs or the pending tick are up to date, the integrator's first-same-as-last
 * stage -- is re-derived on restore by the model's own code (model_state_restored), never taken
 * from bytes.
 *
 * Restore checks, in order (the first failure logs what is wrong and refuses; the instance and
 * any snapshot passed in are unchanged): size, magic, layout version, FMI version,
 * eventModeUsed, model identifier, token, payload size, checksum; then the decoded fields: the
 * mode; bools exactly 0 or 1; every model field finite; time and start time finite, within
 * +-FMU_TIME_MAX and consistent with the mode; every variable against VAR_TABLE (finite,
 * [min, max], Int32 a whole number in range, Boolean 0 or 1); the tick index consistent with
 * time, start time and T_s; then, for a state in Step, Event or Terminated mode, the model's
 * cross-field checks and state checks (model_state_restored). States in Instantiated and
 * Initialization mode are checked variable by variable only (the cross-field checks run at
 * ExitInitializationMode), states in Error mode likewise (nothing computes in Error mode).
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmu_core.h"

#define STATE_MAGIC "RFMUSTAT"
#define STATE_MAGIC_LEN 8u
#define SNAPSHOT_TAG 0x52534E50u /* "RSNP" */

typedef struct {
    uint32_t tag; /* SNAPSHOT_TAG while registered */
    InstanceState s;
} Snapshot;

/* ---- CRC-32 ----------------------------------------------------------------------------------- */
static uint32_t crc32_bytes(const unsigned char *p, size_t n) {
    uint32_t crc = 0xFFFFFFFFu;
    while (n--) {
        int k;
        crc ^= *p++;
        for (k = 0; k < 8; ++k) crc = (crc >> 1) ^ (0xEDB88320u & (0u - (crc & 1u)));
    }
    return ~crc;
}

/* ---- registry ------------------------------------------------------------------------------- */
static long registry_find(const Instance *inst, const void *state) {
    size_t i;
    if (!state) return -1;
    for (i = 0; i < inst->n_states; ++i)
        if (inst->states[i] == state) return (long)i;
    return -1;
}

static bool registry_add(Instance *inst, void *state) {
    if (inst->n_states == inst->cap_states) {
        size_t cap = inst->cap_states ? 2 * inst->cap_states : 8;
        void **grown = (void **)realloc(inst->states, cap * sizeof *grown);
        if (!grown) return false;
        inst->states = grown;
        inst->cap_states = cap;
    }
    inst->states[inst->n_states++] = state;
    return true;
}

static void registry_remove(Instance *inst, long i) {
    inst->states[i] = inst->states[inst->n_states - 1];
    inst->n_states -= 1;
}

void fmu_free_all_states(Instance *inst) {
    size_t i;
    for (i = 0; i < inst->n_states; ++i) {
        ((Snapshot *)inst->states[i])->tag = 0;
        free(inst->states[i]);
    }
    free(inst->states);
    inst->states = NULL;
    inst->n_states = inst->cap_states = 0;
}

/* The registered snapshot `state`, or NULL (logged). */
static Snapshot *own_snapshot(Instance *inst, const char *fn, const void *state,
                              const char *what) {
    if (!state) {
        fmu_log_error(inst, "%s: %s is NULL", fn, what);
        return NULL;
    }
    if (registry_find(inst, state) < 0) {
        fmu_log_error(inst,
                      "%s: %s %p is not a state of this instance (%s of FMU '%s'): only states "
                      "made by this instance's GetFMUState or DeserializeFMUState are accepted; "
                      "serialize a state to move it between instances",
                      fn, what, state, inst->instance_name, MODEL_IDENTIFIER_STR);
        return NULL;
    }
    return (Snapshot *)state;
}

/* The snapshot to write into: *state if registered, a new registered one if *state is NULL. */
static Snapshot *snapshot_slot(Instance *inst, const char *fn, void **state) {
    Snapshot *snap;
    if (*state) return own_snapshot(inst, fn, *state, "*FMUState (not NULL)");
    snap = (Snapshot *)malloc(sizeof *snap);
    if (!snap || !registry_add(inst, snap)) {
        free(snap);
        fmu_log_error(inst, "%s: out of memory", fn);
        return NULL;
    }
    snap->tag = SNAPSHOT_TAG;
    return snap;
}

Status fmu_get_fmu_state(Instance *inst, const char *fn, void **state) {
    Snapshot *snap;
    if (!state) {
        fmu_log_error(inst, "%s: FMUState pointer is NULL", fn);
        return ST_ERROR;
    }
    if (fmu_check_mode(inst, fn, M_ANY) != ST_OK) return ST_ERROR;
    snap = snapshot_slot(inst, fn, state);
    if (!snap) return ST_ERROR;
    memcpy(&snap->s, &inst->s, sizeof inst->s);
    *state = snap;
    return ST_OK;
}

Status fmu_set_fmu_state(Instance *inst, const char *fn, const void *state) {
    const Snapshot *snap;
    if (fmu_check_mode(inst, fn, M_ANY) != ST_OK) return ST_ERROR;
    snap = own_snapshot(inst, fn, state, "FMUState");
    if (!snap) return ST_ERROR;
    memcpy(&inst->s, &snap->s, sizeof inst->s);
    return ST_OK;
}

Status fmu_free_fmu_state(Instance *inst, const char *fn, void **state) {
    long i;
    if (!state || !*state) return ST_OK;
    i = registry_find(inst, *state);
    if (i < 0) {
        own_snapshot(inst, fn, *state, "FMUState"); /* logs */
        return ST_ERROR;
    }
    registry_remove(inst, i);
    ((Snapshot *)*state)->tag = 0;
    free(*state);
    *state = NULL;
    return ST_OK;
}

/* ---- layout --------------------------------------------------------------------------------- */
#define GENERIC_PAYLOAD (4u + 8u + 8u + 8u + 1u + 8u * (size_t)(N_VARS - 1))

static size_t field_size(StateFieldType t) {
    switch (t) {
        case SF_F64: return 8;
        case SF_BOOL: return 1;
        case SF_INT32: return 4;
    }
    return 0;
}

static size_t payload_size(void) {
    size_t n = GENERIC_PAYLOAD;
    int f;
    for (f = 0; f < MODEL_N_STATE_FIELDS; ++f)
        n += field_size(MODEL_STATE_FIELDS[f].type) * (size_t)MODEL_STATE_FIELDS[f].count;
    return n;
}

static size_t header_size(void) {
    return STATE_MAGIC_LEN + 4u * 4u + strlen(MODEL_IDENTIFIER_STR) + 4u +
           strlen(INSTANTIATION_TOKEN) + 8u + 4u;
}

static size_t serial_size(void) { return header_size() + payload_size(); }

/* little-endian writer / reader */
typedef struct {
    unsigned char *p;
} Writer;

static void put_u8(Writer *w, unsigned v) { *w->p++ = (unsigned char)v; }

static void put_u32(Writer *w, uint32_t v) {
    int i;
    for (i = 0; i < 4; ++i) *w->p++ = (unsigned char)(v >> (8 * i));
}

static void put_u64(Writer *w, uint64_t v) {
    int i;
    for (i = 0; i < 8; ++i) *w->p++ = (unsigned char)(v >> (8 * i));
}

static void put_f64(Writer *w, double x) {
    uint64_t v;
    memcpy(&v, &x, sizeof v);
    put_u64(w, v);
}

static void put_bytes(Writer *w, const void *src, size_t n) {
    memcpy(w->p, src, n);
    w->p += n;
}

typedef struct {
    const unsigned char *p;
} Reader;

static unsigned get_u8(Reader *r) { return *r->p++; }

static uint32_t get_u32(Reader *r) {
    uint32_t v = 0;
    int i;
    for (i = 0; i < 4; ++i) v |= (uint32_t)(*r->p++) << (8 * i);
    return v;
}

static uint64_t get_u64(Reader *r) {
    uint64_t v = 0;
    int i;
    for (i = 0; i < 8; ++i) v |= (uint64_t)(*r->p++) << (8 * i);
    return v;
}

static double get_f64(Reader *r) {
    uint64_t v = get_u64(r);
    double x;
    memcpy(&x, &v, sizeof x);
    return x;
}

static void *field_ptr(ModelData *md, const StateField *f, int k) {
    return (unsigned char *)md + f->offset + (size_t)k * (f->type == SF_F64    ? sizeof(double)
                                                          : f->type == SF_BOOL ? sizeof(bool)
                                                                               : sizeof(int));
}

static void write_payload(Writer *w, const InstanceState *s) {
    int vr, f, k;
    put_u32(w, (uint32_t)s->mode);
    put_f64(w, s->time);
    put_f64(w, s->start_time);
    put_u64(w, (uint64_t)s->tick);
    put_u8(w, s->sample_pending ? 1u : 0u);
    for (vr = 1; vr < N_VARS; ++vr) put_f64(w, s->values[vr]);
    for (f = 0; f < MODEL_N_STATE_FIELDS; ++f) {
        const StateField *fd = &MODEL_STATE_FIELDS[f];
        for (k = 0; k < fd->count; ++k) {
            const void *p = field_ptr((ModelData *)&s->model, fd, k);
            switch (fd->type) {
                case SF_F64: put_f64(w, *(const double *)p); break;
                case SF_BOOL: put_u8(w, *(const bool *)p ? 1u : 0u); break;
                case SF_INT32: put_u32(w, (uint32_t)*(const int *)p); break;
            }
        }
    }
}

Status fmu_serialized_size(Instance *inst, const char *fn, const void *state, size_t *size) {
    if (!size) {
        fmu_log_error(inst, "%s: size is NULL", fn);
        return ST_ERROR;
    }
    if (!own_snapshot(inst, fn, state, "FMUState")) return ST_ERROR;
    *size = serial_size();
    return ST_OK;
}

Status fmu_serialize(Instance *inst, const char *fn, const void *state, unsigned char *buf,
                     size_t size) {
    const Snapshot *snap = own_snapshot(inst, fn, state, "FMUState");
    Writer w;
    unsigned char *payload;
    size_t id_len = strlen(MODEL_IDENTIFIER_STR), tok_len = strlen(INSTANTIATION_TOKEN);
    if (!snap) return ST_ERROR;
    if (!buf || size < serial_size()) {
        fmu_log_error(inst, "%s: buffer of %lu bytes is too small: %lu needed", fn,
                      (unsigned long)size, (unsigned long)serial_size());
        return ST_ERROR;
    }
    w.p = buf;
    put_bytes(&w, STATE_MAGIC, STATE_MAGIC_LEN);
    put_u32(&w, FMU_STATE_LAYOUT);
    put_u32(&w, (uint32_t)inst->fmi_version);
    put_u32(&w, inst->event_mode_used ? 1u : 0u);
    put_u32(&w, (uint32_t)id_len);
    put_bytes(&w, MODEL_IDENTIFIER_STR, id_len);
    put_u32(&w, (uint32_t)tok_len);
    put_bytes(&w, INSTANTIATION_TOKEN, tok_len);
    put_u64(&w, (uint64_t)payload_size());
    payload = w.p + 4;
    {
        Writer pw;
        pw.p = payload;
        write_payload(&pw, &snap->s);
    }
    put_u32(&w, crc32_bytes(payload, payload_size()));
    if (size > serial_size()) memset(buf + serial_size(), 0, size - serial_size());
    return ST_OK;
}

/* ---- restore checks ------------------------------------------------------------------------- */
#define REFUSE(...)                                                                   \
    do {                                                                              \
        char what_[600];                                                              \
        snprintf(what_, sizeof what_, __VA_ARGS__);                                   \
        fmu_log_error(inst, "%s: serialized state refused: %s", fn, what_);           \
        return ST_ERROR;                                                              \
    } while (0)

static Status check_header(Instance *inst, const char *fn, const unsigned char *buf,
                           size_t size) {
    Reader r;
    size_t id_len = strlen(MODEL_IDENTIFIER_STR), tok_len = strlen(INSTANTIATION_TOKEN);
    uint32_t layout, fmi, flags, n, stored_crc;
    uint64_t psize;
    if (size < STATE_MAGIC_LEN + 16u || memcmp(buf, STATE_MAGIC, STATE_MAGIC_LEN) != 0)
        REFUSE("the %lu bytes are not a serialized robotfmu FMU state", (unsigned long)size);
    r.p = buf + STATE_MAGIC_LEN;
    layout = get_u32(&r);
    fmi = get_u32(&r);
    flags = get_u32(&r);
    if (layout != FMU_STATE_LAYOUT)
        REFUSE("layout version %lu, this FMU reads version %lu", (unsigned long)layout,
               (unsigned long)FMU_STATE_LAYOUT);
    if (fmi != (uint32_t)inst->fmi_version)
        REFUSE("the state was serialized by the FMI %s build of this FMU; this instance is the "
               "FMI %d.0 build",
               fmi == 2 ? "2.0" : fmi == 3 ? "3.0" : "(unknown)", inst->fmi_version);
    if (flags != (inst->event_mode_used ? 1u : 0u))
        REFUSE("the state was serialized by an instance with eventModeUsed = %s (flags %lu); "
               "this instance has eventModeUsed = %s",
               flags == 1u ? "true" : flags == 0u ? "false" : "(invalid)", (unsigned long)flags,
               inst->event_mode_used ? "true" : "false");
    n = get_u32(&r);
    if (n != id_len || size < (size_t)(r.p - buf) + id_len + 4u ||
        memcmp(r.p, MODEL_IDENTIFIER_STR, id_len) != 0)
        REFUSE("the state was serialized by another FMU (model identifier differs from '%s')",
               MODEL_IDENTIFIER_STR);
    r.p += id_len;
    n = get_u32(&r);
    if (n != tok_len || size < (size_t)(r.p - buf) + tok_len + 12u ||
        memcmp(r.p, INSTANTIATION_TOKEN, tok_len) != 0)
        REFUSE("the state was serialized by a different FMU (instantiation token differs from "
               "'%s': another build of '%s'?)",
               INSTANTIATION_TOKEN, MODEL_IDENTIFIER_STR);
    r.p += tok_len;
    psize = get_u64(&r);
    if (psize != (uint64_t)payload_size() || size != serial_size())
        REFUSE("the state has %lu bytes with a payload of %llu, expected %lu with %lu",
               (unsigned long)size, (unsigned long long)psize, (unsigned long)serial_size(),
               (unsigned long)payload_size());
    stored_crc = get_u32(&r); /* first: r.p is then the payload (the operands of != are
                               * evaluated in no specified order) */
    if (stored_crc != crc32_bytes(r.p, payload_size()))
        REFUSE("checksum (CRC-32) of the %lu-byte payload does not match: the state is "
               "corrupted",
               (unsigned long)payload_size());
    return ST_OK;
}

static const char *type_name(VarType t) {
    switch (t) {
        case VT_FLOAT64: return "Float64";
        case VT_INT32: return "Int32";
        case VT_BOOLEAN: return "Boolean";
        case VT_CLOCK: return "Clock";
    }
    return "?";
}

static Status check_values(Instance *inst, const char *fn, const InstanceState *s) {
    int vr;
    for (vr = 1; vr < N_VARS; ++vr) {
        const VarInfo *v = &VAR_TABLE[vr];
        double x = s->values[vr];
        if (!isfinite(x)) REFUSE("%s = %.17g is not a finite number", v->name, x);
        if (v->type == VT_BOOLEAN || v->type == VT_CLOCK) {
            if (x != 0.0 && x != 1.0)
                REFUSE("%s = %.17g: a %s must be 0 or 1", v->name, x, type_name(v->type));
        } else if (v->type == VT_INT32) {
            if (x != floor(x) || x < -2147483648.0 || x > 2147483647.0)
                REFUSE("%s = %.17g is not an Int32", v->name, x);
        }
        if (x < v->min) REFUSE("%s = %.17g is below its minimum %.17g", v->name, x, v->min);
        if (x > v->max) REFUSE("%s = %.17g is above its maximum %.17g", v->name, x, v->max);
    }
    return ST_OK;
}

static Status check_model_fields(Instance *inst, const char *fn, ModelData *md,
                                 const unsigned char *raw_bools[], int n_raw) {
    int f, k, b = 0;
    char name[96];
    for (f = 0; f < MODEL_N_STATE_FIELDS; ++f) {
        const StateField *fd = &MODEL_STATE_FIELDS[f];
        for (k = 0; k < fd->count; ++k) {
            if (fd->count > 1)
                snprintf(name, sizeof name, "%s%d", fd->name, k + 1);
            else
                snprintf(name, sizeof name, "%s", fd->name);
            if (fd->type == SF_F64) {
                double x = *(const double *)field_ptr(md, fd, k);
                if (!isfinite(x)) REFUSE("model state %s = %.17g is not finite", name, x);
            } else if (fd->type == SF_BOOL) {
                unsigned v = b < n_raw ? *raw_bools[b] : 0u;
                b += 1;
                if (v > 1u) REFUSE("model state %s = %u: a bool must be 0 or 1", name, v);
            }
        }
    }
    return ST_OK;
}

#if MODEL_HAS_CLOCK
static Status check_ticks(Instance *inst, const char *fn, const InstanceState *s) {
    const double ts = model_sample_period(inst);
    const double t = s->time, eps = 1e-9 * ts;
    const long long k = (long long)s->tick;
    if (!(ts >= FMU_SAMPLE_PERIOD_MIN) || !(ts <= FMU_TIME_MAX))
        REFUSE("sample period T_s = %.17g s outside [%g, %g] s", ts, FMU_SAMPLE_PERIOD_MIN,
               FMU_TIME_MAX);
#define TICK_BAD(why)                                                                          \
    REFUSE("tick = %lld is inconsistent with time = %.17g, start time %.17g, T_s = %.17g and "  \
           "sample_pending = %d (%s)",                                                          \
           k, t, s->start_time, ts, s->sample_pending ? 1 : 0, why)
    if (k < 0 || k > FMU_TICK_MAX) TICK_BAD("outside 0 .. 2^53");
    if (s->mode == MODE_INSTANTIATED || s->mode == MODE_INITIALIZATION) {
        if (k != 0 || s->sample_pending) TICK_BAD("before initialization there is no tick");
        return ST_OK;
    }
    if (s->mode == MODE_ERROR) return ST_OK;
    if (k >= 1 && s->start_time + (double)(k - 1) * ts > t + eps)
        TICK_BAD("a tick after the current time is committed");
    if (s->sample_pending) {
        if (fabs(s->start_time + (double)k * ts - t) > eps)
            TICK_BAD("the pending tick is not at the current time");
        if (inst->event_mode_used && s->mode == MODE_STEP)
            TICK_BAD("a tick is pending in Step mode");
    } else if (!inst->event_mode_used && !(s->start_time + (double)k * ts > t + eps)) {
        TICK_BAD("internal sampling leaves the tick at the current time pending");
    }
#undef TICK_BAD
    return ST_OK;
}
#endif

static Status check_generic(Instance *inst, const char *fn, const InstanceState *s,
                            unsigned mode_raw, unsigned pending_raw) {
    Mode m;
    if (mode_raw > (unsigned)MODE_ERROR) REFUSE("mode %u is not a valid mode", mode_raw);
    m = (Mode)mode_raw;
    if (m == MODE_EVENT && !inst->event_mode_used)
        REFUSE("Event mode in an instance with eventModeUsed = false");
    if (pending_raw > 1u) REFUSE("sample_pending = %u: a bool must be 0 or 1", pending_raw);
    if (!isfinite(s->start_time) || fabs(s->start_time) > FMU_TIME_MAX)
        REFUSE("start time = %.17g s outside [-%g, %g] s", s->start_time, FMU_TIME_MAX,
               FMU_TIME_MAX);
    if (!isfinite(s->time) || fabs(s->time) > FMU_TIME_MAX ||
        s->time < s->start_time - FMU_TIME_TOL(s->start_time))
        REFUSE("time = %.17g s is not finite, outside +-%g s or before the start time %.17g s",
               s->time, FMU_TIME_MAX, s->start_time);
    if (m == MODE_INSTANTIATED && (s->time != 0.0 || s->start_time != 0.0))
        REFUSE("time = %.17g, start time = %.17g in Instantiated mode (both are 0 there)",
               s->time, s->start_time);
    if (m == MODE_INITIALIZATION && s->time != s->start_time)
        REFUSE("time = %.17g differs from the start time %.17g in Initialization mode", s->time,
               s->start_time);
#if !MODEL_HAS_CLOCK
    if (s->tick != 0 || s->sample_pending)
        REFUSE("tick = %lld, sample_pending = %d in an FMU without a sample clock",
               (long long)s->tick, s->sample_pending ? 1 : 0);
#endif
    return ST_OK;
}

/* Decode and check the payload into tmp->s (tmp: a scratch copy of the instance). */
static Status decode_payload(Instance *tmp, const char *fn, const unsigned char *payload) {
    Instance *inst = tmp; /* for REFUSE */
    InstanceState *s = &tmp->s;
    Reader r;
    unsigned mode_raw, pending_raw;
    const unsigned char *raw_bools[64];
    int n_raw = 0, vr, f, k;
    Status st;
    memset(s, 0, sizeof *s);
    for (vr = 0; vr < N_VARS; ++vr) s->values[vr] = VAR_TABLE[vr].start;
    model_reset(tmp);
    r.p = payload;
    mode_raw = get_u32(&r);
    s->mode = mode_raw <= (unsigned)MODE_ERROR ? (Mode)mode_raw : MODE_ERROR;
    s->time = get_f64(&r);
    s->start_time = get_f64(&r);
    s->tick = (int64_t)get_u64(&r);
    pending_raw = get_u8(&r);
    s->sample_pending = pending_raw == 1u;
    for (vr = 1; vr < N_VARS; ++vr) s->values[vr] = get_f64(&r);
    s->values[0] = s->time;
    for (f = 0; f < MODEL_N_STATE_FIELDS; ++f) {
        const StateField *fd = &MODEL_STATE_FIELDS[f];
        for (k = 0; k < fd->count; ++k) {
            void *p = field_ptr(&s->model, fd, k);
            switch (fd->type) {
                case SF_F64: *(double *)p = get_f64(&r); break;
                case SF_BOOL:
                    if (n_raw < 64) raw_bools[n_raw++] = r.p;
                    *(bool *)p = get_u8(&r) == 1u;
                    break;
                case SF_INT32: *(int *)p = (int)(int32_t)get_u32(&r); break;
            }
        }
    }
    /* derived flags: outputs and a pending tick are recomputed when next needed */
    s->outputs_dirty = true;
    s->sample_evaluated = false;

    st = check_generic(inst, fn, s, mode_raw, pending_raw);
    if (st != ST_OK) return st;
    st = check_model_fields(inst, fn, &s->model, raw_bools, n_raw);
    if (st != ST_OK) return st;
    st = check_values(inst, fn, s);
    if (st != ST_OK) return st;
#if MODEL_HAS_CLOCK
    st = check_ticks(inst, fn, s);
    if (st != ST_OK) return st;
#endif
    if (s->mode == MODE_STEP || s->mode == MODE_EVENT || s->mode == MODE_TERMINATED) {
        st = model_state_restored(tmp);
        if (st >= ST_ERROR) {
            fmu_log_error(inst, "%s: serialized state refused by the model's checks (see the "
                          "message above)", fn);
            return ST_ERROR;
        }
    }
    return ST_OK;
}

Status fmu_deserialize(Instance *inst, const char *fn, const unsigned char *buf, size_t size,
                       void **state) {
    Instance *tmp;
    Snapshot *snap;
    Status st;
    if (!buf || !state) {
        fmu_log_error(inst, "%s: NULL argument (serializedState or FMUState)", fn);
        return ST_ERROR;
    }
    if (*state && registry_find(inst, *state) < 0) {
        own_snapshot(inst, fn, *state, "*FMUState (not NULL)"); /* logs */
        return ST_ERROR;
    }
    if (check_header(inst, fn, buf, size) != ST_OK) return ST_ERROR;
    tmp = (Instance *)malloc(sizeof *tmp);
    if (!tmp) {
        fmu_log_error(inst, "%s: out of memory", fn);
        return ST_ERROR;
    }
    memcpy(tmp, inst, sizeof *tmp);
    tmp->states = NULL; /* the scratch copy owns nothing */
    tmp->n_states = tmp->cap_states = 0;
    st = decode_payload(tmp, fn, buf + header_size());
    if (st == ST_OK) {
        snap = snapshot_slot(inst, fn, state);
        if (snap) {
            memcpy(&snap->s, &tmp->s, sizeof tmp->s);
            *state = snap;
        } else {
            st = ST_ERROR;
        }
    }
    free(tmp);
    return st == ST_OK ? ST_OK : ST_ERROR;
}
