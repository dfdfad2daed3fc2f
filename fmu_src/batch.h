/* The batch library's interface (not part of the FMU): a whole trial in one call.
 * Used from Python by muscle_fmu.fmu.native through ctypes. */
#ifndef MUSCLE_BATCH_H
#define MUSCLE_BATCH_H

#include <stddef.h>

#if defined(_WIN32)
#define MUSCLE_BATCH_EXPORT __declspec(dllexport)
#elif defined(__GNUC__)
#define MUSCLE_BATCH_EXPORT __attribute__((visibility("default")))
#else
#define MUSCLE_BATCH_EXPORT
#endif

typedef struct MuscleBatch MuscleBatch;   /* one model instance, reused between runs */

MUSCLE_BATCH_EXPORT MuscleBatch *muscle_batch_new(void);
MUSCLE_BATCH_EXPORT void muscle_batch_free(MuscleBatch *b);

/* Run from rest at t = 0 with the table's defaults plus n_set settings (value
 * references of parameters or inputs), v_ext = step_v[k] from step_t[k] on, to the
 * last sample time; out[i * n_vr + j] is output vr_out[j] at t_out[i]. With n_len > 0
 * (and mechanics = 1) the end displacement x_in is imposed, piecewise linear through the
 * knots (len_t[k], len_x[k]) and held outside them, v_in its slope. rtol: the
 * integrator's relative tolerance, 0 for the default (1e-9). Returns 0, or -1 with
 * the reason in message (nothing is written to out after the failing sample). */
MUSCLE_BATCH_EXPORT int muscle_batch_run(MuscleBatch *b, const unsigned int *vr, const double *values, size_t n_set,
                                         const double *step_t, const double *step_v, size_t n_steps,
                                         const double *len_t, const double *len_x, size_t n_len,
                                         const double *t_out, size_t n_out,
                                         const unsigned int *vr_out, size_t n_vr, double rtol,
                                         double *out, char *message, size_t message_size);

/* Step by step, for a host that closes a loop (a physics engine): muscle_batch_begin starts
 * from rest at t = 0 with the defaults plus the settings (as muscle_batch_run); each
 * muscle_batch_advance sets n_in inputs (value references of inputs: x_in, v_in, amplitude,
 * frequency, v_ext, f_load; each checked against its range), advances by h with the
 * co-simulation contract (x_in + v_in (t - t_set) within the step), and writes the outputs
 * vr_out at the step's end to out. Both return 0, or -1 with the reason in message. */
MUSCLE_BATCH_EXPORT int muscle_batch_begin(MuscleBatch *b, const unsigned int *vr, const double *values, size_t n_set,
                                           double rtol, char *message, size_t message_size);
MUSCLE_BATCH_EXPORT int muscle_batch_advance(MuscleBatch *b, const unsigned int *vr_in, const double *values,
                                             size_t n_in, double h, const unsigned int *vr_out, size_t n_vr,
                                             double *out, char *message, size_t message_size);
MUSCLE_BATCH_EXPORT double muscle_batch_time(const MuscleBatch *b);
/* The outputs vr_out now (after begin: at rest, t = 0); 0, or -1 before a good begin. */
MUSCLE_BATCH_EXPORT int muscle_batch_outputs(const MuscleBatch *b, const unsigned int *vr_out, size_t n_vr, double *out);

#endif
