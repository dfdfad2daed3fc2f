/* The check the memory harnesses (harness.c, harness3.c) make of every call: its status. */
#ifndef HARNESS_EXPECT_H
#define HARNESS_EXPECT_H

#include <stdio.h>

static int failures;

#define EXPECT(call, status)                                                      \
    do {                                                                          \
        int got_ = (int)(call);                                                   \
        if (got_ != (int)(status)) {                                              \
            fprintf(stderr, "line %d: %s gave %d, expected %d\n", __LINE__, #call, \
                    got_, (int)(status));                                         \
            failures++;                                                           \
        }                                                                         \
    } while (0)

#endif
