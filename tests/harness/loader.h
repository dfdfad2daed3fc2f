/* Loading an FMU's library at run time, as a C host does: dlopen, or LoadLibrary on
 * Windows. Shared by the FMI 2.0 and 3.0 drivers. */
#ifndef HARNESS_LOADER_H
#define HARNESS_LOADER_H

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#ifdef _WIN32
#include <windows.h>
typedef HMODULE Library;
static Library open_library(const char *path) { return LoadLibraryA(path); }
static void *symbol(Library lib, const char *name) { return (void *)(size_t)GetProcAddress(lib, name); }
#else
#include <dlfcn.h>
typedef void *Library;
static Library open_library(const char *path) { return dlopen(path, RTLD_NOW | RTLD_LOCAL); }
static void *symbol(Library lib, const char *name) { return dlsym(lib, name); }
#endif

typedef void (*Function)(void);

static Function need(Library lib, const char *name)
{
    void *p = symbol(lib, name);
    Function f;
    if (!p) {
        fprintf(stderr, "driver: the library does not export %s\n", name);
        exit(2);
    }
    memcpy(&f, &p, sizeof f);   /* ISO C has no cast from an object to a function pointer */
    return f;
}

#endif
