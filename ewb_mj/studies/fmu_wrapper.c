/* The C side of the ewb-mj caliper FMU (FMI 2.0 co-simulation): every fmi2 function, each
 * forwarded to the Python slave in the FMU's resources (resources/ewb_caliper_slave.py,
 * ewb_mj/studies/fmu_slave.py in the repository) through the CPython API.
 *
 * Python: the process's interpreter if it has one (an importer written in Python, e.g.
 * fmpy), else this library starts one (Py_InitializeEx) on the first fmi2Instantiate and
 * leaves it running until the process exits (MuJoCo and numba are not made to be finalised).
 * Every call takes the GIL with PyGILState_Ensure, so any thread may call.
 *
 * ewb-mj fmu compiles it: cc -shared -fPIC -fvisibility=hidden -I<Python include>
 * -DEWB_PYTHON_HOME="<sys.base_prefix>" [-DEWB_LIBPYTHON="<LIBDIR>/<INSTSONAME>" -L<LIBDIR> -lpython3.X
 * -Wl,-rpath,<LIBDIR>] -ldl.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>

#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* FMI 2.0 types (as fmi2TypesPlatform.h, fmi2FunctionTypes.h of the standard). */
typedef void* fmi2Component;
typedef void* fmi2ComponentEnvironment;
typedef void* fmi2FMUstate;
typedef unsigned int fmi2ValueReference;
typedef double fmi2Real;
typedef int fmi2Integer;
typedef int fmi2Boolean;
typedef char fmi2Char;
typedef const fmi2Char* fmi2String;
typedef char fmi2Byte;
typedef enum { fmi2OK, fmi2Warning, fmi2Discard, fmi2Error, fmi2Fatal, fmi2Pending } fmi2Status;
typedef enum { fmi2ModelExchange, fmi2CoSimulation } fmi2Type;
typedef enum { fmi2DoStepStatus, fmi2PendingStatus, fmi2LastSuccessfulTime, fmi2Terminated } fmi2StatusKind;
typedef void (*fmi2CallbackLogger)(fmi2ComponentEnvironment, fmi2String, fmi2Status, fmi2String, fmi2String, ...);
typedef void* (*fmi2CallbackAllocateMemory)(size_t, size_t);
typedef void (*fmi2CallbackFreeMemory)(void*);
typedef void (*fmi2StepFinished)(fmi2ComponentEnvironment, fmi2Status);
typedef struct {
    const fmi2CallbackLogger logger;
    const fmi2CallbackAllocateMemory allocateMemory;
    const fmi2CallbackFreeMemory freeMemory;
    const fmi2StepFinished stepFinished;
    const fmi2ComponentEnvironment componentEnvironment;
} fmi2CallbackFunctions;

#define EXPORT __attribute__((visibility("default")))

typedef struct {
    PyObject* module; /* the slave module, loaded from the resources */
    PyObject* slave;  /* its Slave instance */
    fmi2CallbackLogger logger;
    fmi2ComponentEnvironment env;
    char name[256];
} Instance;

static void log_message(const Instance* inst, fmi2String name, fmi2Status status, const char* text) {
    if (inst != NULL && inst->logger != NULL) {
        inst->logger(inst->env, name, status, status == fmi2OK ? "logAll" : "logStatusError", "%s", text);
    } else {
        fprintf(stderr, "ewb-mj FMU %s: %s\n", name ? name : "", text);
    }
}

/* The text of the pending Python exception (cleared), into buf. */
static void exception_text(char* buf, size_t size) {
    PyObject *type = NULL, *value = NULL, *tb = NULL;
    PyErr_Fetch(&type, &value, &tb);
    PyObject* str = value ? PyObject_Str(value) : NULL;
    const char* text = str ? PyUnicode_AsUTF8(str) : NULL;
    snprintf(buf, size, "%s: %s", type ? ((PyTypeObject*)type)->tp_name : "error", text ? text : "(no message)");
    Py_XDECREF(str);
    Py_XDECREF(type);
    Py_XDECREF(value);
    Py_XDECREF(tb);
    PyErr_Clear();
}

/* The Python installation the FMU was built with (its sys.base_prefix), the home of the
 * interpreter this library starts when the process has none (PYTHONHOME overrides it). */
#ifndef EWB_PYTHON_HOME
#define EWB_PYTHON_HOME ""
#endif

/* The libpython this library is linked against (empty: none; the process must have Python). */
#ifndef EWB_LIBPYTHON
#define EWB_LIBPYTHON ""
#endif

static int ensure_python(char* buf, size_t size) {
    if (Py_IsInitialized()) return 0;
    if (EWB_LIBPYTHON[0] != '\0') {
        /* The host loaded this library RTLD_LOCAL, and libpython with it: make libpython's
         * symbols global, or the extension modules Python loads (numpy, MuJoCo) cannot bind. */
        if (dlopen(EWB_LIBPYTHON, RTLD_NOW | RTLD_GLOBAL) == NULL) {
            snprintf(buf, size, "cannot load %s: %s", EWB_LIBPYTHON, dlerror());
            return -1;
        }
    }
    PyConfig config;
    PyConfig_InitPythonConfig(&config);
    config.install_signal_handlers = 0; /* the host keeps its signals */
    PyStatus status = PyStatus_Ok();
    const char* home = getenv("PYTHONHOME");
    if ((home == NULL || home[0] == '\0') && EWB_PYTHON_HOME[0] != '\0') {
        status = PyConfig_SetBytesString(&config, &config.home, EWB_PYTHON_HOME);
    }
    if (!PyStatus_Exception(status)) status = Py_InitializeFromConfig(&config);
    PyConfig_Clear(&config);
    if (PyStatus_Exception(status)) {
        snprintf(buf, size, "cannot start Python (home %s): %s", EWB_PYTHON_HOME,
                 status.err_msg ? status.err_msg : "unknown error");
        return -1;
    }
    PyEval_SaveThread(); /* release the GIL: each call takes it with PyGILState_Ensure */
    return 0;
}

static const char* LOADER =
    "def load(location):\n"
    "    import importlib.util, pathlib, urllib.parse, urllib.request\n"
    "    parsed = urllib.parse.urlparse(location)\n"
    "    path = pathlib.Path(urllib.request.url2pathname(parsed.path)) if parsed.scheme == 'file' \\\n"
    "        else pathlib.Path(location)\n"
    "    spec = importlib.util.spec_from_file_location('ewb_caliper_slave', path / 'ewb_caliper_slave.py')\n"
    "    module = importlib.util.module_from_spec(spec)\n"
    "    spec.loader.exec_module(module)\n"
    "    return module\n";

/* slave_module.call(target, method, *args) -> (ok, result); returns a new reference to the
 * result, or NULL with the error logged (GIL held). */
static PyObject* call_slave(Instance* inst, const char* method, PyObject* args_tail) {
    PyObject* call = PyObject_GetAttrString(inst->module, "call");
    if (call == NULL) {
        char buf[1024];
        exception_text(buf, sizeof buf);
        log_message(inst, inst->name, fmi2Error, buf);
        return NULL;
    }
    Py_ssize_t n = args_tail ? PyTuple_Size(args_tail) : 0;
    PyObject* args = PyTuple_New(n + 2);
    Py_INCREF(inst->slave);
    PyTuple_SET_ITEM(args, 0, inst->slave);
    PyTuple_SET_ITEM(args, 1, PyUnicode_FromString(method));
    for (Py_ssize_t i = 0; i < n; i++) {
        PyObject* item = PyTuple_GET_ITEM(args_tail, i);
        Py_INCREF(item);
        PyTuple_SET_ITEM(args, i + 2, item);
    }
    PyObject* out = PyObject_CallObject(call, args);
    Py_DECREF(args);
    Py_DECREF(call);
    if (out == NULL) {
        char buf[1024];
        exception_text(buf, sizeof buf);
        log_message(inst, inst->name, fmi2Error, buf);
        return NULL;
    }
    PyObject* ok = PyTuple_GetItem(out, 0);
    PyObject* result = PyTuple_GetItem(out, 1);
    if (ok == NULL || result == NULL || !PyObject_IsTrue(ok)) {
        const char* text = result && PyUnicode_Check(result) ? PyUnicode_AsUTF8(result) : "failed";
        char buf[1024];
        snprintf(buf, sizeof buf, "%s: %s", method, text ? text : "failed");
        log_message(inst, inst->name, fmi2Error, buf);
        PyErr_Clear();
        Py_DECREF(out);
        return NULL;
    }
    Py_INCREF(result);
    Py_DECREF(out);
    return result;
}

/* A call whose result is ignored. */
static fmi2Status simple_call(fmi2Component c, const char* method, PyObject* args_tail) {
    Instance* inst = (Instance*)c;
    if (inst == NULL) return fmi2Error;
    PyGILState_STATE gil = PyGILState_Ensure();
    PyObject* r = call_slave(inst, method, args_tail);
    Py_XDECREF(args_tail);
    fmi2Status status = r ? fmi2OK : fmi2Error;
    Py_XDECREF(r);
    PyGILState_Release(gil);
    return status;
}

static PyObject* vr_list(const fmi2ValueReference vr[], size_t nvr) {
    PyObject* list = PyList_New((Py_ssize_t)nvr);
    for (size_t i = 0; i < nvr; i++) PyList_SET_ITEM(list, (Py_ssize_t)i, PyLong_FromUnsignedLong(vr[i]));
    return list;
}

/* --- common functions --------------------------------------------------------------- */
EXPORT const char* fmi2GetTypesPlatform(void) { return "default"; }
EXPORT const char* fmi2GetVersion(void) { return "2.0"; }

EXPORT fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                                      const fmi2String categories[]) {
    (void)loggingOn; (void)nCategories; (void)categories;
    return c ? fmi2OK : fmi2Error;
}

EXPORT fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                                     fmi2String fmuResourceLocation, const fmi2CallbackFunctions* functions,
                                     fmi2Boolean visible, fmi2Boolean loggingOn) {
    (void)fmuGUID; (void)visible; (void)loggingOn;
    Instance* inst = (Instance*)calloc(1, sizeof(Instance));
    if (inst == NULL) return NULL;
    if (functions != NULL) {
        inst->logger = functions->logger;
        inst->env = functions->componentEnvironment;
    }
    snprintf(inst->name, sizeof inst->name, "%s", instanceName ? instanceName : "");
    if (fmuType != fmi2CoSimulation) {
        log_message(inst, inst->name, fmi2Error, "this FMU is for co-simulation only");
        free(inst);
        return NULL;
    }
    if (fmuResourceLocation == NULL) {
        log_message(inst, inst->name, fmi2Error, "no resource location");
        free(inst);
        return NULL;
    }
    char buf[1024];
    if (ensure_python(buf, sizeof buf) != 0) {
        log_message(inst, inst->name, fmi2Error, buf);
        free(inst);
        return NULL;
    }
    PyGILState_STATE gil = PyGILState_Ensure();
    PyObject* globals = PyDict_New();
    PyDict_SetItemString(globals, "__builtins__", PyEval_GetBuiltins());
    PyObject* ran = PyRun_String(LOADER, Py_file_input, globals, globals);
    PyObject* load = ran ? PyDict_GetItemString(globals, "load") : NULL; /* borrowed */
    inst->module = load ? PyObject_CallFunction(load, "s", fmuResourceLocation) : NULL;
    Py_XDECREF(ran);
    Py_DECREF(globals);
    if (inst->module == NULL) {
        exception_text(buf, sizeof buf);
        log_message(inst, inst->name, fmi2Error, buf);
        PyGILState_Release(gil);
        free(inst);
        return NULL;
    }
    PyObject* call = PyObject_GetAttrString(inst->module, "call");
    PyObject* out = call ? PyObject_CallFunction(call, "Osss", inst->module, "create", fmuResourceLocation,
                                                 inst->name) : NULL;
    Py_XDECREF(call);
    if (out != NULL && PyObject_IsTrue(PyTuple_GetItem(out, 0))) {
        inst->slave = PyTuple_GetItem(out, 1);
        Py_INCREF(inst->slave);
    } else {
        if (out == NULL) {
            exception_text(buf, sizeof buf);
        } else {
            const char* text = PyUnicode_AsUTF8(PyTuple_GetItem(out, 1));
            snprintf(buf, sizeof buf, "fmi2Instantiate: %s", text ? text : "failed");
            PyErr_Clear();
        }
        log_message(inst, inst->name, fmi2Error, buf);
    }
    Py_XDECREF(out);
    if (inst->slave == NULL) {
        Py_DECREF(inst->module);
        PyGILState_Release(gil);
        free(inst);
        return NULL;
    }
    PyGILState_Release(gil);
    return inst;
}

EXPORT void fmi2FreeInstance(fmi2Component c) {
    Instance* inst = (Instance*)c;
    if (inst == NULL) return;
    PyGILState_STATE gil = PyGILState_Ensure();
    Py_XDECREF(inst->slave);
    Py_XDECREF(inst->module);
    PyGILState_Release(gil);
    free(inst);
}

EXPORT fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                                      fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    (void)toleranceDefined; (void)tolerance; (void)stopTimeDefined; (void)stopTime;
    if (c == NULL) return fmi2Error;
    PyGILState_STATE gil = PyGILState_Ensure();
    PyObject* args = Py_BuildValue("(d)", startTime);
    PyGILState_Release(gil);
    return simple_call(c, "setup_experiment", args);
}

EXPORT fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    return simple_call(c, "enter_initialization_mode", NULL);
}

EXPORT fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    return simple_call(c, "exit_initialization_mode", NULL);
}

EXPORT fmi2Status fmi2Terminate(fmi2Component c) { return simple_call(c, "terminate", NULL); }
EXPORT fmi2Status fmi2Reset(fmi2Component c) { return simple_call(c, "reset", NULL); }

EXPORT fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    Instance* inst = (Instance*)c;
    if (inst == NULL) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    PyGILState_STATE gil = PyGILState_Ensure();
    PyObject* args = Py_BuildValue("(N)", vr_list(vr, nvr));
    PyObject* r = call_slave(inst, "get_real", args);
    Py_DECREF(args);
    fmi2Status status = fmi2Error;
    if (r != NULL && PyList_Check(r) && (size_t)PyList_Size(r) == nvr) {
        for (size_t i = 0; i < nvr; i++) value[i] = PyFloat_AsDouble(PyList_GET_ITEM(r, (Py_ssize_t)i));
        status = PyErr_Occurred() ? fmi2Error : fmi2OK;
        PyErr_Clear();
    }
    Py_XDECREF(r);
    PyGILState_Release(gil);
    return status;
}

EXPORT fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
    Instance* inst = (Instance*)c;
    if (inst == NULL) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    PyGILState_STATE gil = PyGILState_Ensure();
    PyObject* args = Py_BuildValue("(N)", vr_list(vr, nvr));
    PyObject* r = call_slave(inst, "get_integer", args);
    Py_DECREF(args);
    fmi2Status status = fmi2Error;
    if (r != NULL && PyList_Check(r) && (size_t)PyList_Size(r) == nvr) {
        for (size_t i = 0; i < nvr; i++) value[i] = (fmi2Integer)PyLong_AsLong(PyList_GET_ITEM(r, (Py_ssize_t)i));
        status = PyErr_Occurred() ? fmi2Error : fmi2OK;
        PyErr_Clear();
    }
    Py_XDECREF(r);
    PyGILState_Release(gil);
    return status;
}

EXPORT fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
    (void)vr; (void)value;
    return c != NULL && nvr == 0 ? fmi2OK : fmi2Error; /* the FMU has no Boolean variables */
}

EXPORT fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
    (void)vr; (void)value;
    return c != NULL && nvr == 0 ? fmi2OK : fmi2Error; /* no String variables */
}

EXPORT fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    if (c == NULL) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    PyGILState_STATE gil = PyGILState_Ensure();
    PyObject* values = PyList_New((Py_ssize_t)nvr);
    for (size_t i = 0; i < nvr; i++) PyList_SET_ITEM(values, (Py_ssize_t)i, PyFloat_FromDouble(value[i]));
    PyObject* args = Py_BuildValue("(NN)", vr_list(vr, nvr), values);
    PyGILState_Release(gil);
    return simple_call(c, "set_real", args);
}

EXPORT fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                 const fmi2Integer value[]) {
    if (c == NULL) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    PyGILState_STATE gil = PyGILState_Ensure();
    PyObject* values = PyList_New((Py_ssize_t)nvr);
    for (size_t i = 0; i < nvr; i++) PyList_SET_ITEM(values, (Py_ssize_t)i, PyLong_FromLong(value[i]));
    PyObject* args = Py_BuildValue("(NN)", vr_list(vr, nvr), values);
    PyGILState_Release(gil);
    return simple_call(c, "set_integer", args);
}

EXPORT fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                 const fmi2Boolean value[]) {
    (void)vr; (void)value;
    return c != NULL && nvr == 0 ? fmi2OK : fmi2Error;
}

EXPORT fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
    (void)vr; (void)value;
    return c != NULL && nvr == 0 ? fmi2OK : fmi2Error;
}

/* --- FMU state, directional derivatives: not supported (the model description says so) --- */
EXPORT fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate* state) { (void)c; (void)state; return fmi2Error; }
EXPORT fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state) { (void)c; (void)state; return fmi2Error; }
EXPORT fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate* state) { (void)c; (void)state; return fmi2Error; }
EXPORT fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate state, size_t* size) {
    (void)c; (void)state; (void)size; return fmi2Error;
}
EXPORT fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate state, fmi2Byte bytes[], size_t size) {
    (void)c; (void)state; (void)bytes; (void)size; return fmi2Error;
}
EXPORT fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte bytes[], size_t size, fmi2FMUstate* state) {
    (void)c; (void)bytes; (void)size; (void)state; return fmi2Error;
}
EXPORT fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown[], size_t nUnknown,
                                               const fmi2ValueReference vKnown[], size_t nKnown,
                                               const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
    (void)c; (void)vUnknown; (void)nUnknown; (void)vKnown; (void)nKnown; (void)dvKnown; (void)dvUnknown;
    return fmi2Error;
}

/* --- co-simulation ------------------------------------------------------------------- */
EXPORT fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                              const fmi2Integer order[], const fmi2Real value[]) {
    (void)c; (void)vr; (void)nvr; (void)order; (void)value; return fmi2Error;
}
EXPORT fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                               const fmi2Integer order[], fmi2Real value[]) {
    (void)c; (void)vr; (void)nvr; (void)order; (void)value; return fmi2Error;
}

EXPORT fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                             fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    (void)noSetFMUStatePriorToCurrentPoint;
    if (c == NULL) return fmi2Error;
    PyGILState_STATE gil = PyGILState_Ensure();
    PyObject* args = Py_BuildValue("(dd)", currentCommunicationPoint, communicationStepSize);
    PyGILState_Release(gil);
    return simple_call(c, "do_step", args);
}

EXPORT fmi2Status fmi2CancelStep(fmi2Component c) { (void)c; return fmi2Error; }
EXPORT fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status* value) {
    (void)c; (void)s; (void)value; return fmi2Discard;
}
EXPORT fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real* value) {
    (void)c; (void)s; (void)value; return fmi2Discard;
}
EXPORT fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer* value) {
    (void)c; (void)s; (void)value; return fmi2Discard;
}
EXPORT fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean* value) {
    (void)c; (void)s; (void)value; return fmi2Discard;
}
EXPORT fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String* value) {
    (void)c; (void)s; (void)value; return fmi2Discard;
}
