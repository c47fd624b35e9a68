/* The FMI 2.0 co-simulation API of this project's FMUs: a thin C layer over the Python slave.
 *
 * Every FMI call is forwarded to one method of the Python object (`fmi_*` methods of
 * fmu_src/cosim_slave.py::CoSimSlave), which returns the FMI status; all policy (the FMI state
 * machine, value references, validation, messages) lives there, in one place. This layer only
 *   - keeps a registry of live instances, so that a call on a freed or foreign pointer returns
 *     fmi2Error instead of touching freed memory;
 *   - turns a Python exception into fmi2Error with the traceback in the log, never fmi2Fatal:
 *     the instance keeps working;
 *   - forwards the Python side's messages to the master's logger;
 *   - starts the interpreter if the host has none and never finalises it (finalising an
 *     interpreter that has loaded numpy or Pinocchio is unsupported, and a second instance
 *     after the first is freed must find it alive);
 *   - refuses every call once the host's interpreter is finalising or gone (a master's exit
 *     handlers often terminate and free the instances after a Python host has finalised):
 *     fmi2Error and a line on stderr (the master's logger may itself be Python), never a crash.
 * It replaces pythonfmu's export library, whose setters and getters can fail only with
 * fmi2Fatal. The host must be a Python process (fmpy, libcosimpy) or preload libpython, as
 * for pythonfmu.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>

#include <pthread.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

#define MAGIC 0x666c6965u /* "flie" */

typedef struct Instance {
    unsigned magic;
    struct Instance *next;
    PyObject *slave;              /* the Python CoSimSlave */
    PyObject *strings;            /* keeps the last fmi2GetString results alive */
    fmi2CallbackLogger logger;
    fmi2ComponentEnvironment env;
    char *name;
} Instance;

static Instance *live = NULL;
static pthread_mutex_t live_lock = PTHREAD_MUTEX_INITIALIZER;
static pthread_once_t python_once = PTHREAD_ONCE_INIT;

static void start_python(void)
{
    if (!Py_IsInitialized()) {
        Py_InitializeEx(0);
        PyEval_SaveThread(); /* release the GIL: every call takes it with PyGILState_Ensure */
    }
}

/* Once finalisation has begun (after the host's atexit handlers), taking the GIL from a master's
 * thread can hang or crash and the slave objects are being torn down; after it there is no
 * interpreter at all. (No atexit handler of our own: it would outlive this library when the
 * master unloads it, as fmpy does at fmi2FreeInstance.) */
static int python_alive(void)
{
#if PY_VERSION_HEX >= 0x030D0000
    return Py_IsInitialized() && !Py_IsFinalizing();
#else
    return Py_IsInitialized() && !_Py_IsFinalizing();
#endif
}

static fmi2Status refuse_without_python(const char *call, const char *name)
{
    fprintf(stderr, "%s (instance '%s'): refused with fmi2Error: the host's Python interpreter is finalising "
            "or finalised; call it before the host exits\n", call, name ? name : "");
    fflush(stderr);
    return fmi2Error;
}

static Instance *find_live(fmi2Component c)
{
    Instance *found = NULL;
    pthread_mutex_lock(&live_lock);
    for (Instance *i = live; i != NULL; i = i->next)
        if ((void *)i == c && i->magic == MAGIC) { found = i; break; }
    pthread_mutex_unlock(&live_lock);
    return found;
}

static void log_text(Instance *inst, fmi2Status status, const char *category, const char *text)
{
    if (inst->logger != NULL)
        inst->logger(inst->env, inst->name, status, category, text);
}

/* Log the pending Python exception (with its traceback) as fmi2Error and clear it. */
static void log_exception(Instance *inst, const char *call)
{
    PyObject *type, *value, *tb;
    PyErr_Fetch(&type, &value, &tb);
    PyErr_NormalizeException(&type, &value, &tb);
    PyObject *text = NULL;
    PyObject *traceback = PyImport_ImportModule("traceback");
    if (traceback != NULL && type != NULL) {
        PyObject *lines = PyObject_CallMethod(traceback, "format_exception", "OOO", type,
                                              value ? value : Py_None, tb ? tb : Py_None);
        if (lines != NULL) {
            PyObject *empty = PyUnicode_FromString("");
            text = PyUnicode_Join(empty, lines);
            Py_DECREF(empty);
            Py_DECREF(lines);
        }
    }
    PyErr_Clear();
    char message[8192];
    snprintf(message, sizeof message, "%s raised inside the FMU (the instance is still usable): %s", call,
             text ? PyUnicode_AsUTF8(text) : "unknown error");
    PyErr_Clear();
    log_text(inst, fmi2Error, "logStatusError", message);
    Py_XDECREF(text);
    Py_XDECREF(traceback);
    Py_XDECREF(type);
    Py_XDECREF(value);
    Py_XDECREF(tb);
}

/* Forward the messages the Python side queued: [(status, category, text), ...]. */
static void forward_messages(Instance *inst)
{
    PyObject *messages = PyObject_CallMethod(inst->slave, "fmi_messages", NULL);
    if (messages == NULL) { log_exception(inst, "fmi_messages"); return; }
    Py_ssize_t n = PyList_Check(messages) ? PyList_Size(messages) : 0;
    for (Py_ssize_t k = 0; k < n; k++) {
        PyObject *m = PyList_GetItem(messages, k);
        long status;
        const char *category, *text;
        if (PyArg_ParseTuple(m, "lss", &status, &category, &text))
            log_text(inst, (fmi2Status)status, category, text);
        else
            PyErr_Clear();
    }
    Py_DECREF(messages);
}

/* Call slave.<method>(*args) (args is stolen); NULL on an exception, which is logged. */
static PyObject *invoke(Instance *inst, const char *method, PyObject *args)
{
    PyObject *result = NULL;
    PyObject *fn = PyObject_GetAttrString(inst->slave, method);
    if (fn != NULL && args != NULL)
        result = PyObject_CallObject(fn, args);
    Py_XDECREF(fn);
    Py_XDECREF(args);
    if (result == NULL)
        log_exception(inst, method);
    forward_messages(inst);
    return result;
}

static fmi2Status as_status(PyObject *result)
{
    if (result == NULL)
        return fmi2Error;
    long s = PyLong_AsLong(result);
    Py_DECREF(result);
    if (PyErr_Occurred()) { PyErr_Clear(); return fmi2Error; }
    return (s >= fmi2OK && s <= fmi2Error) ? (fmi2Status)s : fmi2Error; /* never fatal */
}

static fmi2Status call_status(Instance *inst, const char *method, PyObject *args)
{
    return as_status(invoke(inst, method, args));
}

#define ENTER(c)                                                    \
    Instance *inst = find_live(c);                                  \
    if (inst == NULL) return fmi2Error;                             \
    if (!python_alive()) return refuse_without_python(__func__, inst->name); \
    PyGILState_STATE gil = PyGILState_Ensure();
#define LEAVE(status)                            \
    do { fmi2Status s_ = (status); PyGILState_Release(gil); return s_; } while (0)

static PyObject *vr_list(const fmi2ValueReference vr[], size_t nvr)
{
    PyObject *list = PyList_New((Py_ssize_t)nvr);
    for (size_t k = 0; k < nvr; k++)
        PyList_SetItem(list, (Py_ssize_t)k, PyLong_FromUnsignedLong(vr[k]));
    return list;
}

/* slave.fmi_get(kind, vrs) -> (status, values); values checked for length. */
static PyObject *get_values(Instance *inst, const char *kind, const fmi2ValueReference vr[], size_t nvr,
                            fmi2Status *status)
{
    PyObject *result = invoke(inst, "fmi_get", Py_BuildValue("(sN)", kind, vr_list(vr, nvr)));
    *status = fmi2Error;
    if (result == NULL)
        return NULL;
    PyObject *values = NULL;
    long s;
    if (PyArg_ParseTuple(result, "lO", &s, &values) && PyList_Check(values) && PyList_Size(values) == (Py_ssize_t)nvr) {
        Py_INCREF(values);
        *status = (s >= fmi2OK && s <= fmi2Error) ? (fmi2Status)s : fmi2Error;
    } else {
        PyErr_Clear();
        log_text(inst, fmi2Error, "logStatusError", "internal error: fmi_get returned a malformed result");
        values = NULL;
    }
    Py_DECREF(result);
    return values;
}

/* ---------------------------------------------------------------------------------------- */
const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn)
{
    Instance *inst = calloc(1, sizeof *inst);
    if (inst == NULL) return NULL;
    inst->magic = MAGIC;
    inst->name = strdup(instanceName ? instanceName : "");
    if (functions != NULL) { inst->logger = functions->logger; inst->env = functions->componentEnvironment; }
    if (fmuType != fmi2CoSimulation || fmuResourceLocation == NULL) {
        log_text(inst, fmi2Error, "logStatusError",
                 fmuType != fmi2CoSimulation ? "this FMU supports co-simulation only (fmi2CoSimulation)"
                                             : "fmuResourceLocation is missing");
        free(inst->name); free(inst);
        return NULL;
    }
    pthread_once(&python_once, start_python);
    if (!python_alive()) {
        refuse_without_python("fmi2Instantiate", inst->name);
        free(inst->name); free(inst);
        return NULL;
    }
    PyGILState_STATE gil = PyGILState_Ensure();
    /* The resources folder holds cosim_slave.py, which does the rest (in Python). */
    PyObject *result = NULL;
    PyObject *sys_path = PySys_GetObject("path"); /* borrowed */
    PyObject *location = PyUnicode_FromString(fmuResourceLocation);
    PyObject *urllib = PyImport_ImportModule("urllib.parse");
    PyObject *request = PyImport_ImportModule("urllib.request");
    PyObject *parsed = urllib ? PyObject_CallMethod(urllib, "urlparse", "O", location) : NULL;
    PyObject *path_part = parsed ? PyObject_GetAttrString(parsed, "path") : NULL;
    PyObject *folder = (request && path_part) ? PyObject_CallMethod(request, "url2pathname", "O", path_part) : NULL;
    if (folder != NULL && sys_path != NULL && PySequence_Contains(sys_path, folder) == 0)
        PyList_Insert(sys_path, 0, folder);
    PyObject *module = folder ? PyImport_ImportModule("cosim_slave") : NULL;
    if (module != NULL)
        result = PyObject_CallMethod(module, "fmi_instantiate", "Ossii", folder, instanceName ? instanceName : "",
                                     fmuGUID ? fmuGUID : "", (int)visible, (int)loggingOn);
    if (result == NULL) {
        log_exception(inst, "fmi2Instantiate");
    } else {
        inst->slave = result;
        forward_messages(inst);
    }
    Py_XDECREF(module); Py_XDECREF(folder); Py_XDECREF(path_part); Py_XDECREF(parsed);
    Py_XDECREF(request); Py_XDECREF(urllib); Py_XDECREF(location);
    PyGILState_Release(gil);
    if (result == NULL) { free(inst->name); free(inst); return NULL; }
    pthread_mutex_lock(&live_lock);
    inst->next = live;
    live = inst;
    pthread_mutex_unlock(&live_lock);
    return inst;
}

void fmi2FreeInstance(fmi2Component c)
{
    Instance *inst = find_live(c);
    if (inst == NULL) return; /* freed already, or not ours: nothing to do */
    pthread_mutex_lock(&live_lock);
    for (Instance **p = &live; *p != NULL; p = &(*p)->next)
        if (*p == inst) { *p = inst->next; break; }
    pthread_mutex_unlock(&live_lock);
    if (python_alive()) {
        PyGILState_STATE gil = PyGILState_Ensure();
        PyObject *r = PyObject_CallMethod(inst->slave, "fmi_free", NULL);
        if (r == NULL) PyErr_Clear();
        Py_XDECREF(r);
        Py_XDECREF(inst->strings);
        Py_DECREF(inst->slave);
        PyGILState_Release(gil);
    } /* else the interpreter owns (or has freed) the Python objects: only the C side is freed */
    inst->magic = 0;
    free(inst->name);
    free(inst);
}

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories, const fmi2String categories[])
{
    ENTER(c);
    PyObject *cats = PyList_New(0);
    for (size_t k = 0; k < nCategories && categories != NULL; k++) {
        PyObject *s = PyUnicode_FromString(categories[k] ? categories[k] : "");
        PyList_Append(cats, s);
        Py_DECREF(s);
    }
    LEAVE(call_status(inst, "fmi_set_debug_logging", Py_BuildValue("(iN)", (int)loggingOn, cats)));
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance, fmi2Real startTime,
                               fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    ENTER(c);
    LEAVE(call_status(inst, "fmi_setup_experiment",
                      Py_BuildValue("(iddid)", (int)toleranceDefined, tolerance, startTime, (int)stopTimeDefined, stopTime)));
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    ENTER(c);
    LEAVE(call_status(inst, "fmi_enter_initialization_mode", PyTuple_New(0)));
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    ENTER(c);
    LEAVE(call_status(inst, "fmi_exit_initialization_mode", PyTuple_New(0)));
}

fmi2Status fmi2Terminate(fmi2Component c)
{
    ENTER(c);
    LEAVE(call_status(inst, "fmi_terminate", PyTuple_New(0)));
}

fmi2Status fmi2Reset(fmi2Component c)
{
    ENTER(c);
    LEAVE(call_status(inst, "fmi_reset", PyTuple_New(0)));
}

/* -- values ------------------------------------------------------------------------------ */
fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[])
{
    ENTER(c);
    fmi2Status status;
    PyObject *values = get_values(inst, "Real", vr, nvr, &status);
    for (size_t k = 0; values != NULL && k < nvr; k++)
        value[k] = PyFloat_AsDouble(PyList_GetItem(values, (Py_ssize_t)k));
    if (PyErr_Occurred()) { PyErr_Clear(); status = fmi2Error; }
    Py_XDECREF(values);
    LEAVE(status);
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[])
{
    ENTER(c);
    fmi2Status status;
    PyObject *values = get_values(inst, "Integer", vr, nvr, &status);
    for (size_t k = 0; values != NULL && k < nvr; k++)
        value[k] = (fmi2Integer)PyLong_AsLong(PyList_GetItem(values, (Py_ssize_t)k));
    if (PyErr_Occurred()) { PyErr_Clear(); status = fmi2Error; }
    Py_XDECREF(values);
    LEAVE(status);
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[])
{
    ENTER(c);
    fmi2Status status;
    PyObject *values = get_values(inst, "Boolean", vr, nvr, &status);
    for (size_t k = 0; values != NULL && k < nvr; k++)
        value[k] = PyObject_IsTrue(PyList_GetItem(values, (Py_ssize_t)k)) ? fmi2True : fmi2False;
    Py_XDECREF(values);
    LEAVE(status);
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[])
{
    ENTER(c);
    fmi2Status status;
    PyObject *values = get_values(inst, "String", vr, nvr, &status);
    if (values != NULL) {
        Py_XDECREF(inst->strings);
        inst->strings = values; /* the UTF-8 buffers live as long as the list */
        for (size_t k = 0; k < nvr; k++) {
            value[k] = PyUnicode_AsUTF8(PyList_GetItem(values, (Py_ssize_t)k));
            if (value[k] == NULL) { PyErr_Clear(); value[k] = ""; status = fmi2Error; }
        }
    }
    LEAVE(status);
}

static fmi2Status set_values(Instance *inst, const char *kind, const fmi2ValueReference vr[], size_t nvr, PyObject *values)
{
    return call_status(inst, "fmi_set", Py_BuildValue("(sNN)", kind, vr_list(vr, nvr), values));
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[])
{
    ENTER(c);
    PyObject *values = PyList_New((Py_ssize_t)nvr);
    for (size_t k = 0; k < nvr; k++) PyList_SetItem(values, (Py_ssize_t)k, PyFloat_FromDouble(value[k]));
    LEAVE(set_values(inst, "Real", vr, nvr, values));
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[])
{
    ENTER(c);
    PyObject *values = PyList_New((Py_ssize_t)nvr);
    for (size_t k = 0; k < nvr; k++) PyList_SetItem(values, (Py_ssize_t)k, PyLong_FromLong(value[k]));
    LEAVE(set_values(inst, "Integer", vr, nvr, values));
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[])
{
    ENTER(c);
    PyObject *values = PyList_New((Py_ssize_t)nvr);
    for (size_t k = 0; k < nvr; k++) PyList_SetItem(values, (Py_ssize_t)k, PyBool_FromLong(value[k]));
    LEAVE(set_values(inst, "Boolean", vr, nvr, values));
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[])
{
    ENTER(c);
    PyObject *values = PyList_New((Py_ssize_t)nvr);
    for (size_t k = 0; k < nvr; k++) PyList_SetItem(values, (Py_ssize_t)k, PyUnicode_FromString(value[k] ? value[k] : ""));
    LEAVE(set_values(inst, "String", vr, nvr, values));
}

/* -- FMU state: a Python object held by the master ---------------------------------------- */
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *state)
{
    ENTER(c);
    PyObject *s = invoke(inst, "fmi_get_state", PyTuple_New(0));
    if (s == NULL) LEAVE(fmi2Error);
    if (state == NULL) { Py_DECREF(s); LEAVE(fmi2Error); }
    if (*state != NULL) Py_DECREF((PyObject *)*state); /* FMI: an existing state is overwritten */
    *state = (fmi2FMUstate)s;
    LEAVE(fmi2OK);
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state)
{
    ENTER(c);
    if (state == NULL) {
        log_text(inst, fmi2Error, "logStatusError", "fmi2SetFMUstate: the state is NULL");
        LEAVE(fmi2Error);
    }
    Py_INCREF((PyObject *)state);
    LEAVE(call_status(inst, "fmi_set_state", Py_BuildValue("(N)", (PyObject *)state)));
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *state)
{
    ENTER(c);
    if (state != NULL && *state != NULL) {
        Py_DECREF((PyObject *)*state);
        *state = NULL;
    }
    LEAVE(fmi2OK);
}

static PyObject *serialized(Instance *inst, fmi2FMUstate state)
{
    if (state == NULL) {
        log_text(inst, fmi2Error, "logStatusError", "serialising an FMU state: the state is NULL");
        return NULL;
    }
    Py_INCREF((PyObject *)state);
    PyObject *bytes = invoke(inst, "fmi_serialize", Py_BuildValue("(N)", (PyObject *)state));
    if (bytes != NULL && !PyBytes_Check(bytes)) { Py_DECREF(bytes); bytes = NULL; }
    return bytes;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate state, size_t *size)
{
    ENTER(c);
    PyObject *bytes = serialized(inst, state);
    if (bytes == NULL) LEAVE(fmi2Error);
    *size = (size_t)PyBytes_Size(bytes);
    Py_DECREF(bytes);
    LEAVE(fmi2OK);
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate state, fmi2Byte serializedState[], size_t size)
{
    ENTER(c);
    PyObject *bytes = serialized(inst, state);
    if (bytes == NULL) LEAVE(fmi2Error);
    if ((size_t)PyBytes_Size(bytes) > size) {
        Py_DECREF(bytes);
        log_text(inst, fmi2Error, "logStatusError",
                 "fmi2SerializeFMUstate: the buffer is smaller than fmi2SerializedFMUstateSize said");
        LEAVE(fmi2Error);
    }
    memcpy(serializedState, PyBytes_AsString(bytes), (size_t)PyBytes_Size(bytes));
    Py_DECREF(bytes);
    LEAVE(fmi2OK);
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size, fmi2FMUstate *state)
{
    ENTER(c);
    PyObject *s = invoke(inst, "fmi_deserialize", Py_BuildValue("(y#)", serializedState, (Py_ssize_t)size));
    if (s == NULL || state == NULL) { Py_XDECREF(s); LEAVE(fmi2Error); }
    *state = (fmi2FMUstate)s;
    LEAVE(fmi2OK);
}

/* -- what these FMUs do not provide: a clear error, never a crash ------------------------- */
static fmi2Status unsupported(fmi2Component c, const char *what)
{
    ENTER(c);
    LEAVE(call_status(inst, "fmi_unsupported", Py_BuildValue("(s)", what)));
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown[], size_t nUnknown,
                                        const fmi2ValueReference vKnown[], size_t nKnown, const fmi2Real dvKnown[],
                                        fmi2Real dvUnknown[])
{
    return unsupported(c, "fmi2GetDirectionalDerivative (providesDirectionalDerivative is false)");
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[])
{
    return unsupported(c, "fmi2SetRealInputDerivatives (canInterpolateInputs is false; the platform's "
                          "derivatives are inputs of their own)");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[])
{
    return unsupported(c, "fmi2GetRealOutputDerivatives (maxOutputDerivativeOrder is 0)");
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    ENTER(c);
    LEAVE(call_status(inst, "fmi_do_step", Py_BuildValue("(ddi)", currentCommunicationPoint, communicationStepSize,
                                                          (int)noSetFMUStatePriorToCurrentPoint)));
}

fmi2Status fmi2CancelStep(fmi2Component c)
{
    return unsupported(c, "fmi2CancelStep (doStep is synchronous: it never returns fmi2Pending)");
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value)
{
    return unsupported(c, "fmi2GetStatus (doStep is synchronous)");
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value)
{
    if (s != fmi2LastSuccessfulTime)
        return unsupported(c, "fmi2GetRealStatus of a kind other than fmi2LastSuccessfulTime");
    ENTER(c);
    PyObject *t = invoke(inst, "fmi_last_successful_time", PyTuple_New(0));
    if (t == NULL) LEAVE(fmi2Error);
    *value = PyFloat_AsDouble(t);
    Py_DECREF(t);
    if (PyErr_Occurred()) { PyErr_Clear(); LEAVE(fmi2Error); }
    LEAVE(fmi2OK);
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value)
{
    return unsupported(c, "fmi2GetIntegerStatus");
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value)
{
    if (s != fmi2Terminated)
        return unsupported(c, "fmi2GetBooleanStatus of a kind other than fmi2Terminated");
    ENTER(c);
    *value = fmi2False; /* the FMU never asks the master to end the simulation */
    LEAVE(fmi2OK);
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value)
{
    return unsupported(c, "fmi2GetStringStatus");
}
