/* FMU state (instance.h): a copy of the model, and its serialized form: a header (magic,
 * version, size, checksum, the build's GUID) before the model's bytes. The FMI call state is
 * not part of it. The serialized form is the same for the FMI 2.0 and 3.0 FMUs of one build. */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include "guid.h"
#include "instance.h"

#define SERIAL_MAGIC "MUSCLEFS"
#define SERIAL_VERSION 1u

typedef struct {
    char magic[8];
    uint32_t version;
    uint32_t model_size;
    uint64_t checksum;
    char guid[64];
} SerialHeader;

#define SERIAL_SIZE (sizeof(SerialHeader) + sizeof(Model))

static int out_of_memory(Instance *inst, const char *fn)
{
    return inst_fail(inst, "%s: out of memory (%u bytes)", fn, (unsigned)sizeof(Model));
}

int inst_get_state(Instance *inst, const char *fn, void **state)
{
    if (!state)
        return inst_refuse(inst, "%s: the FMU state pointer must not be NULL", fn);
    Model *copy = *state ? (Model *)*state : inst->host->alloc(inst, sizeof(Model));
    if (!copy)
        return out_of_memory(inst, fn);
    *copy = inst->m;
    *state = copy;
    return ST_OK;
}

int inst_set_state(Instance *inst, const char *fn, const void *state)
{
    if (!state)
        return inst_refuse(inst, "%s: the FMU state must not be NULL", fn);
    inst->m = *(const Model *)state;
    inst->m.ramp = inst->kind != KIND_ME;   /* a state saved by a CS instance ramps x_in; in ME it does not */
    return ST_OK;
}

int inst_free_state(Instance *inst, void **state)
{
    if (state && *state) {
        inst->host->release(inst, *state);
        *state = NULL;
    }
    return ST_OK;
}

static uint64_t checksum(const void *data, size_t n)   /* FNV-1a, 64 bit */
{
    const unsigned char *p = data;
    uint64_t h = 1469598103934665603ull;
    for (size_t k = 0; k < n; k++)
        h = (h ^ p[k]) * 1099511628211ull;
    return h;
}

int inst_state_size(Instance *inst, const char *fn, const void *state, size_t *size)
{
    if (!state || !size)
        return inst_refuse(inst, "%s: the FMU state and size must not be NULL", fn);
    *size = SERIAL_SIZE;
    return ST_OK;
}

int inst_serialize(Instance *inst, const char *fn, const void *state, unsigned char out[], size_t size)
{
    if (!state || !out)
        return inst_refuse(inst, "%s: the FMU state and buffer must not be NULL", fn);
    if (size < SERIAL_SIZE)
        return inst_refuse(inst, "%s: buffer of %u bytes; expected %u", fn, (unsigned)size, (unsigned)SERIAL_SIZE);
    SerialHeader h;
    memset(&h, 0, sizeof h);
    memcpy(h.magic, SERIAL_MAGIC, 8);
    h.version = SERIAL_VERSION;
    h.model_size = (uint32_t)sizeof(Model);
    h.checksum = checksum(state, sizeof(Model));
    snprintf(h.guid, sizeof h.guid, "%s", MODEL_GUID);
    memcpy(out, &h, sizeof h);
    memcpy(out + sizeof h, state, sizeof(Model));
    return ST_OK;
}

/* A deserialized model must be one this build could have made. */
static const char *implausible(const Model *m)
{
    const Stimulus *s = &m->stim;
    if (s->first < 0 || s->first >= HISTORY_CAPACITY || s->count < 0 || s->count > HISTORY_CAPACITY)
        return "delay history indices out of range";
    for (int vr = 0; vr < NUM_VARS; vr++)
        if (isnan(m->r[vr]))
            return "a variable is NaN";
    return NULL;
}

/* Why the bytes are not a state of this build, or NULL. */
static const char *not_a_state(const unsigned char in[], size_t size, char *why, size_t n)
{
    SerialHeader h;
    if (size < sizeof h) {
        snprintf(why, n, "%u bytes is too short for a state header (%u)", (unsigned)size, (unsigned)sizeof h);
        return why;
    }
    memcpy(&h, in, sizeof h);
    if (memcmp(h.magic, SERIAL_MAGIC, 8) != 0)
        return "not a muscle FMU state (bad magic)";
    if (h.version != SERIAL_VERSION) {
        snprintf(why, n, "state version %u; expected %u", h.version, SERIAL_VERSION);
        return why;
    }
    h.guid[sizeof h.guid - 1] = '\0';
    if (strcmp(h.guid, MODEL_GUID) != 0) {
        snprintf(why, n, "state from another build (GUID %s; expected %s)", h.guid, MODEL_GUID);
        return why;
    }
    if (h.model_size != sizeof(Model) || size != SERIAL_SIZE) {
        snprintf(why, n, "%u bytes; expected %u", (unsigned)size, (unsigned)SERIAL_SIZE);
        return why;
    }
    if (checksum(in + sizeof h, sizeof(Model)) != h.checksum)
        return "checksum mismatch (corrupted state)";
    return implausible((const Model *)(const void *)(in + sizeof h));
}

int inst_deserialize(Instance *inst, const char *fn, const unsigned char in[], size_t size, void **state)
{
    char buf[160];
    if (!in || !state)
        return inst_refuse(inst, "%s: the buffer and FMU state pointer must not be NULL", fn);
    const char *why = not_a_state(in, size, buf, sizeof buf);
    if (why)
        return inst_refuse(inst, "%s: %s", fn, why);
    Model *copy = *state ? (Model *)*state : inst->host->alloc(inst, sizeof(Model));
    if (!copy)
        return out_of_memory(inst, fn);
    memcpy(copy, in + sizeof(SerialHeader), sizeof(Model));
    *state = copy;
    return ST_OK;
}
