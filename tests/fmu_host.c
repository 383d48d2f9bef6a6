/* A minimal FMI 2.0 co-simulation importer with no Python in it (tests/test_fmu.py):
 *   fmu_host UNZIPPED_FMU_DIR VOLTAGE STOP_TIME STEP
 * loads binaries/linux64/EwbCaliper.so, holds the voltage, prints "t clamp_force_n" per step. */
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>

typedef void* (*instantiate_t)(const char*, int, const char*, const char*, const void*, int, int);
typedef int (*setup_t)(void*, int, double, double, int, double);
typedef int (*plain_t)(void*);
typedef int (*set_real_t)(void*, const unsigned*, size_t, const double*);
typedef int (*get_real_t)(void*, const unsigned*, size_t, double*);
typedef int (*do_step_t)(void*, double, double, int);
typedef void (*free_t)(void*);

static void logger(void* env, const char* name, int status, const char* category, const char* message, ...) {
    (void)env; (void)category;
    va_list ap;
    va_start(ap, message);
    fprintf(stderr, "[%s %d] ", name, status);
    vfprintf(stderr, message, ap);
    fprintf(stderr, "\n");
    va_end(ap);
}

struct callbacks { void* logger; void* allocate; void* free; void* step_finished; void* env; };

int main(int argc, char** argv) {
    if (argc != 5) return 2;
    char path[4096], uri[4096];
    snprintf(path, sizeof path, "%s/binaries/linux64/EwbCaliper.so", argv[1]);
    snprintf(uri, sizeof uri, "file://%s/resources", argv[1]);
    void* lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!lib) { fprintf(stderr, "dlopen: %s\n", dlerror()); return 1; }
    instantiate_t instantiate = (instantiate_t)dlsym(lib, "fmi2Instantiate");
    setup_t setup = (setup_t)dlsym(lib, "fmi2SetupExperiment");
    plain_t enter = (plain_t)dlsym(lib, "fmi2EnterInitializationMode");
    plain_t exit_init = (plain_t)dlsym(lib, "fmi2ExitInitializationMode");
    plain_t terminate = (plain_t)dlsym(lib, "fmi2Terminate");
    set_real_t set_real = (set_real_t)dlsym(lib, "fmi2SetReal");
    get_real_t get_real = (get_real_t)dlsym(lib, "fmi2GetReal");
    do_step_t do_step = (do_step_t)dlsym(lib, "fmi2DoStep");
    free_t free_instance = (free_t)dlsym(lib, "fmi2FreeInstance");
    struct callbacks cb = { (void*)logger, (void*)calloc, (void*)free, NULL, NULL };
    void* c = instantiate("host", 1, "", uri, &cb, 0, 0);
    if (!c) { fprintf(stderr, "instantiate failed\n"); return 1; }
    double voltage = atof(argv[2]), stop = atof(argv[3]), h = atof(argv[4]);
    unsigned vr_voltage = 0, vr_force = 3;
    if (setup(c, 0, 0.0, 0.0, 1, stop) || enter(c) || set_real(c, &vr_voltage, 1, &voltage) || exit_init(c)) {
        fprintf(stderr, "initialisation failed\n");
        return 1;
    }
    long n = (long)(stop / h + 0.5);
    for (long k = 0; k < n; k++) {
        if (do_step(c, k * h, h, 1)) { fprintf(stderr, "doStep failed\n"); return 1; }
        double force;
        get_real(c, &vr_force, 1, &force);
        printf("%.17g %.17g\n", (k + 1) * h, force);
    }
    terminate(c);
    free_instance(c);
    return 0;
}
