/* The PI force controller's law, the same as src/muscle_fmu/control/controller_fmu.py
 * (PIForce): target profiles, output limits, conditional-integration anti-windup.
 * No FMI types. */
#ifndef CONTROLLER_PI_H
#define CONTROLLER_PI_H

#define PI_TABLE_MAX 256
#define PI_MESSAGE_SIZE 256

enum { PI_STEP, PI_RAMP, PI_SINE, PI_TABLE };

typedef struct {
    int profile;
    double target_level, target_time, ramp_duration, sine_amplitude, sine_frequency;
    double kp, ki, u_bias, u_min, u_max, f_reach;
    int n_table;
    double table_t[PI_TABLE_MAX], table_f[PI_TABLE_MAX];
    double integral, u;
    int started;
    char message[PI_MESSAGE_SIZE];
} PIForce;

void pi_defaults(PIForce *c);
/* Parse "T:F,T:F,..." into the table; 0, or -1 with c->message naming the item. */
int pi_set_table(PIForce *c, const char *text);
/* 0, or -1 with c->message naming the parameter and what was expected. */
int pi_check(PIForce *c);
double pi_target(const PIForce *c, double t);
double pi_peak_target(const PIForce *c);
/* The amplitude to hold over [t, t + h], from the force measured at t. */
double pi_step(PIForce *c, double t, double h, double f);

#endif
