/* The arithmetic of the plant's sub-steps that is not dynamics: the drives' current lag, joint friction, the
 * semi-implicit Euler update, and the contact models at the tool (contact_models.c).
 *
 * The plant's sub-step loop (teleop/sim_hw/robot_plant.py) runs ten times per 1 ms control cycle: per sub-step,
 * Pinocchio's ABA gives ddq, then the state is advanced and the next sub-step's friction is added to its torque.
 * As numpy calls on 7- or 10-element vectors that is eight calls of ~0.4 us each, mostly call overhead; here it is
 * one. The laws are those documented in drive_model.py (friction) and robot_plant.py (integrator). In contact,
 * one more call per sub-step takes the tool's twist, evaluates the environment and adds J^T w (contact_substep).
 *
 * Arguments are float64 buffers (numpy arrays, C-contiguous unless said otherwise), checked on every call.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <stdarg.h>

#include "contact_models.h"

typedef struct {
    Py_buffer view;
    int held;
} Buffer;

static int get_buffer(PyObject *obj, Buffer *b, Py_ssize_t length, int writable, const char *name) {
    int flags = PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | (writable ? PyBUF_WRITABLE : 0);
    b->held = 0;
    if (PyObject_GetBuffer(obj, &b->view, flags) != 0) {
        PyErr_Format(PyExc_TypeError, "%s must be a C-contiguous%s float64 array", name, writable ? " writable" : "");
        return -1;
    }
    b->held = 1;
    if (b->view.itemsize != 8 || b->view.format == NULL || strcmp(b->view.format, "d") != 0) {
        PyErr_Format(PyExc_TypeError, "%s must be a float64 array", name);
        return -1;
    }
    if (length >= 0 && b->view.len != length * 8) {
        PyErr_Format(PyExc_ValueError, "%s must have %zd elements, got %zd", name, length, b->view.len / 8);
        return -1;
    }
    return 0;
}

static void release(Buffer *b) {
    if (b->held) {
        PyBuffer_Release(&b->view);
        b->held = 0;
    }
}

/* release(b) for each of the count Buffer pointers that follow */
static void release_all(int count, ...) {
    va_list buffers;
    va_start(buffers, count);
    for (int i = 0; i < count; ++i) release(va_arg(buffers, Buffer *));
    va_end(buffers);
}

/* 0 when the call has the expected number of arguments, else -1 with a TypeError naming the signature */
static int expect_args(Py_ssize_t nargs, Py_ssize_t expected, const char *signature) {
    if (nargs == expected) return 0;
    PyErr_Format(PyExc_TypeError, "%s takes %zd arguments, got %zd", signature, expected, nargs);
    return -1;
}

/* tau += -b' dq - clip((I/dt - b') dq, +-F_c): gains = [stick_gain (n), viscous_gain (n), coulomb (n)] with
 * stick_gain = -(I/dt - b'), viscous_gain = -b'. */
static void friction(const double *dq, double *tau, const double *gains, Py_ssize_t n) {
    const double *stick = gains, *viscous = gains + n, *coulomb = gains + 2 * n;
    for (Py_ssize_t i = 0; i < n; ++i) {
        double s = stick[i] * dq[i];
        if (s > coulomb[i]) s = coulomb[i];
        else if (s < -coulomb[i]) s = -coulomb[i];
        tau[i] += s + viscous[i] * dq[i];
    }
}

PyDoc_STRVAR(add_friction_doc,
"add_friction(dq, tau, gains)\n--\n\n"
"tau (n,) += the stick-slip friction torque at velocity dq (n,); gains (3n,) = [stick_gain, viscous_gain,\n"
"coulomb] (DriveModel.friction_gains).");

static PyObject *add_friction(PyObject *self, PyObject *const *args, Py_ssize_t nargs) {
    if (expect_args(nargs, 3, "add_friction(dq, tau, gains)") != 0) return NULL;
    Buffer dq = {.held = 0}, tau = {.held = 0}, gains = {.held = 0};
    PyObject *result = NULL;
    if (get_buffer(args[0], &dq, -1, 0, "dq") != 0) goto done;
    Py_ssize_t n = dq.view.len / 8;
    if (get_buffer(args[1], &tau, n, 1, "tau") != 0) goto done;
    if (get_buffer(args[2], &gains, 3 * n, 0, "gains") != 0) goto done;
    friction(dq.view.buf, tau.view.buf, gains.view.buf, n);
    result = Py_NewRef(Py_None);
done:
    release_all(3, &gains, &tau, &dq);
    return result;
}

PyDoc_STRVAR(advance_doc,
"advance(state, ddq, dt, tau_next, gains)\n--\n\n"
"One semi-implicit Euler step of state (2n,) = [q, dq] with the acceleration ddq (n,) over dt [s]:\n"
"dq += dt ddq, then q += dt dq. Then, unless tau_next is None, tau_next (n,) += the friction torque at the\n"
"new dq (add_friction with gains (3n,), or nothing when gains is None).");

static PyObject *advance(PyObject *self, PyObject *const *args, Py_ssize_t nargs) {
    if (expect_args(nargs, 5, "advance(state, ddq, dt, tau_next, gains)") != 0) return NULL;
    double dt = PyFloat_AsDouble(args[2]);
    if (dt == -1.0 && PyErr_Occurred()) return NULL;
    Buffer state = {.held = 0}, ddq = {.held = 0}, tau = {.held = 0}, gains = {.held = 0};
    PyObject *result = NULL;
    if (get_buffer(args[0], &state, -1, 1, "state") != 0) goto done;
    Py_ssize_t n = state.view.len / 16;
    if (state.view.len != 16 * n) {
        PyErr_SetString(PyExc_ValueError, "state must have an even number of elements ([q, dq])");
        goto done;
    }
    if (get_buffer(args[1], &ddq, n, 0, "ddq") != 0) goto done;
    if (args[3] != Py_None && args[4] != Py_None) {  /* checked before anything is written */
        if (get_buffer(args[3], &tau, n, 1, "tau_next") != 0) goto done;
        if (get_buffer(args[4], &gains, 3 * n, 0, "gains") != 0) goto done;
    }
    double *q = state.view.buf, *dq = q + n;
    const double *a = ddq.view.buf;
    for (Py_ssize_t i = 0; i < n; ++i) {
        dq[i] += dt * a[i];
        q[i] += dt * dq[i];
    }
    if (tau.held) friction(dq, tau.view.buf, gains.view.buf, n);
    result = Py_NewRef(Py_None);
done:
    release_all(4, &gains, &tau, &ddq, &state);
    return result;
}

PyDoc_STRVAR(drive_rows_doc,
"drive_rows(current, command, limit, torque_per_amp, mean_factors, end_factor, rows)\n--\n\n"
"The drives over one control step (DriveModel.current_profile): the command (n,) [A] saturated at +-limit (n,),\n"
"rows (S, n) filled with the motor torque [N m] of each sub-step, torque_per_amp (u + (i - u) m_k) with the\n"
"lag's mean factors m_k (S,), and current (n,) [A] advanced in place to u + (i - u) end_factor.");

static PyObject *drive_rows(PyObject *self, PyObject *const *args, Py_ssize_t nargs) {
    if (expect_args(nargs, 7, "drive_rows(current, command, limit, torque_per_amp, mean_factors, end_factor, rows)") != 0)
        return NULL;
    double end_factor = PyFloat_AsDouble(args[5]);
    if (end_factor == -1.0 && PyErr_Occurred()) return NULL;
    Buffer current = {.held = 0}, command = {.held = 0}, limit = {.held = 0}, tpa = {.held = 0}, mean = {.held = 0},
           rows = {.held = 0};
    PyObject *result = NULL;
    if (get_buffer(args[0], &current, -1, 1, "current") != 0) goto done;
    Py_ssize_t n = current.view.len / 8;
    if (get_buffer(args[1], &command, n, 0, "command") != 0) goto done;
    if (get_buffer(args[2], &limit, n, 0, "limit") != 0) goto done;
    if (get_buffer(args[3], &tpa, n, 0, "torque_per_amp") != 0) goto done;
    if (get_buffer(args[4], &mean, -1, 0, "mean_factors") != 0) goto done;
    Py_ssize_t substeps = mean.view.len / 8;
    if (get_buffer(args[6], &rows, substeps * n, 1, "rows") != 0) goto done;
    double *i_a = current.view.buf, *out = rows.view.buf;
    const double *u_cmd = command.view.buf, *lim = limit.view.buf, *k = tpa.view.buf, *m = mean.view.buf;
    for (Py_ssize_t j = 0; j < n; ++j) {
        double u = u_cmd[j];
        if (u > lim[j]) u = lim[j];
        else if (u < -lim[j]) u = -lim[j];
        double error = i_a[j] - u;
        for (Py_ssize_t s = 0; s < substeps; ++s) out[s * n + j] = k[j] * (u + error * m[s]);
        i_a[j] = u + error * end_factor;
    }
    result = Py_NewRef(Py_None);
done:
    release_all(6, &rows, &mean, &tpa, &limit, &command, &current);
    return result;
}

PyDoc_STRVAR(add_jt_wrench_doc,
"add_jt_wrench(tau, jacobian, wrench)\n--\n\n"
"tau (n,) += jacobian^T wrench: the joint torque of a wrench (6,) [N, N m] at a frame whose Jacobian is\n"
"jacobian (6, n) (any strides). One call instead of a transpose product and an add.");

/* a float64 matrix of the given shape with any strides (a Jacobian, a rotation) */
static int get_matrix(PyObject *obj, Buffer *b, Py_ssize_t rows, Py_ssize_t cols, const char *name) {
    b->held = 0;
    if (PyObject_GetBuffer(obj, &b->view, PyBUF_STRIDES | PyBUF_FORMAT) != 0) {
        PyErr_Format(PyExc_TypeError, "%s must be a float64 array of shape (%zd, %zd)", name, rows, cols);
        return -1;
    }
    b->held = 1;
    Py_buffer *v = &b->view;
    if (v->ndim != 2 || v->shape[0] != rows || v->shape[1] != cols || v->itemsize != 8 || v->format == NULL ||
        strcmp(v->format, "d") != 0 || v->strides[0] % 8 != 0 || v->strides[1] % 8 != 0) {
        PyErr_Format(PyExc_ValueError, "%s must be a float64 array of shape (%zd, %zd)", name, rows, cols);
        return -1;
    }
    return 0;
}

/* tau (n) += J^T wrench with J (6, n) given by its buffer (any strides) */
static void jt_wrench(const Py_buffer *jac, const double *w, double *tau, Py_ssize_t n) {
    const char *base = jac->buf;
    for (Py_ssize_t j = 0; j < n; ++j) {
        double sum = 0.0;
        for (int r = 0; r < 6; ++r) sum += *(const double *)(base + r * jac->strides[0] + j * jac->strides[1]) * w[r];
        tau[j] += sum;
    }
}

static PyObject *add_jt_wrench(PyObject *self, PyObject *const *args, Py_ssize_t nargs) {
    if (expect_args(nargs, 3, "add_jt_wrench(tau, jacobian, wrench)") != 0) return NULL;
    Buffer tau = {.held = 0}, wrench = {.held = 0}, jac = {.held = 0};
    PyObject *result = NULL;
    if (get_buffer(args[0], &tau, -1, 1, "tau") != 0) goto done;
    Py_ssize_t n = tau.view.len / 8;
    if (get_buffer(args[2], &wrench, 6, 0, "wrench") != 0) goto done;
    if (get_matrix(args[1], &jac, 6, n, "jacobian") != 0) goto done;
    jt_wrench(&jac.view, wrench.view.buf, tau.view.buf, n);
    result = Py_NewRef(Py_None);
done:
    release_all(3, &jac, &wrench, &tau);
    return result;
}

/* --- the contact models ------------------------------------------------------------------------------------ */

#define MAX_MODELS 16

typedef struct {
    Buffer buffers[MAX_MODELS];
    Py_ssize_t count;
} Models;

static void release_models(Models *m) {
    for (Py_ssize_t i = 0; i < m->count; ++i) release(&m->buffers[i]);
    m->count = 0;
}

/* the models of a tuple, each a writable float64 array of its kind's length */
static int get_models(PyObject *obj, Models *m) {
    m->count = 0;
    if (!PyTuple_Check(obj)) {
        PyErr_SetString(PyExc_TypeError, "models must be a tuple of contact-model arrays");
        return -1;
    }
    Py_ssize_t count = PyTuple_GET_SIZE(obj);
    if (count > MAX_MODELS) {
        PyErr_Format(PyExc_ValueError, "at most %d contact models at once, got %zd", MAX_MODELS, count);
        return -1;
    }
    for (Py_ssize_t i = 0; i < count; ++i) {
        Buffer *b = &m->buffers[i];
        if (get_buffer(PyTuple_GET_ITEM(obj, i), b, -1, 1, "each contact model") != 0) {
            if (b->held) ++m->count;  /* released with the others */
            return -1;
        }
        ++m->count;
        const double *model = b->view.buf;
        size_t length = b->view.len >= 8 ? contact_model_length(model[0]) : 0;
        if (length == 0 || (size_t)(b->view.len / 8) != length) {
            PyErr_Format(PyExc_ValueError, "contact model %zd: unknown kind code or wrong length (%zd slots)", i,
                         b->view.len / 8);
            return -1;
        }
    }
    return 0;
}

static Rotation rotation_of(const Buffer *b) {
    Rotation R = {b->view.buf, b->view.strides[0] / 8, b->view.strides[1] / 8};
    return R;
}

/* out = the sum of the wrenches of the models in contact (zero if none); returns whether any is in contact */
static int models_wrench(Models *m, const double p[3], Rotation R, const double v[3], const double w[3],
                         double out[6]) {
    int any = 0;
    double part[6];
    for (Py_ssize_t i = 0; i < m->count; ++i) {
        if (!contact_model_wrench(m->buffers[i].view.buf, p, R, v, w, part)) continue;
        for (int j = 0; j < 6; ++j) out[j] = any ? out[j] + part[j] : part[j];
        any = 1;
    }
    if (!any) for (int j = 0; j < 6; ++j) out[j] = 0.0;
    return any;
}

PyDoc_STRVAR(environment_wrench_doc,
"environment_wrench(models, p, R, v, w, out) -> bool\n--\n\n"
"One sub-step of the contact models (a tuple of model arrays, see contact_models.h) at a tool tip p (3,) [m]\n"
"with rotation R (3, 3) (any strides), velocity v (3,) [m/s] and angular velocity w (3,) [rad/s], world frame:\n"
"out (6,) = the summed wrench [N, N m] of those in contact, on the tool, about the tip. Advances each model's\n"
"state; returns whether any is in contact.");

static PyObject *environment_wrench(PyObject *self, PyObject *const *args, Py_ssize_t nargs) {
    if (expect_args(nargs, 6, "environment_wrench(models, p, R, v, w, out)") != 0) return NULL;
    Models models = {.count = 0};
    Buffer p = {.held = 0}, R = {.held = 0}, v = {.held = 0}, w = {.held = 0}, out = {.held = 0};
    PyObject *result = NULL;
    if (get_buffer(args[1], &p, 3, 0, "p") != 0) goto done;
    if (get_matrix(args[2], &R, 3, 3, "R") != 0) goto done;
    if (get_buffer(args[3], &v, 3, 0, "v") != 0) goto done;
    if (get_buffer(args[4], &w, 3, 0, "w") != 0) goto done;
    if (get_buffer(args[5], &out, 6, 1, "out") != 0) goto done;
    if (get_models(args[0], &models) != 0) goto done;
    result = PyBool_FromLong(models_wrench(&models, p.view.buf, rotation_of(&R), v.view.buf, w.view.buf, out.view.buf));
done:
    release_models(&models);
    release_all(5, &out, &w, &v, &R, &p);
    return result;
}

PyDoc_STRVAR(contact_substep_doc,
"contact_substep(models, jacobian, dq, twist, p, R, tau, wrench, R_log) -> bool\n--\n\n"
"The contact part of one plant sub-step: twist (6,) = jacobian (6, n) (any strides) dq (n,), i.e. the tool's\n"
"[v, w]; wrench (6,) = environment_wrench(models, p, R, v, w); tau (n,) += jacobian^T wrench; and unless\n"
"R_log is None, R_log (3, 3) = R (for the sensor model). Returns whether any model is in contact.");

static PyObject *contact_substep(PyObject *self, PyObject *const *args, Py_ssize_t nargs) {
    if (expect_args(nargs, 9, "contact_substep(models, jacobian, dq, twist, p, R, tau, wrench, R_log)") != 0)
        return NULL;
    Models models = {.count = 0};
    Buffer jac = {.held = 0}, dq = {.held = 0}, twist = {.held = 0}, p = {.held = 0}, R = {.held = 0},
           tau = {.held = 0}, wrench = {.held = 0}, R_log = {.held = 0};
    PyObject *result = NULL;
    if (get_buffer(args[2], &dq, -1, 0, "dq") != 0) goto done;
    Py_ssize_t n = dq.view.len / 8;
    if (get_matrix(args[1], &jac, 6, n, "jacobian") != 0) goto done;
    if (get_buffer(args[3], &twist, 6, 1, "twist") != 0) goto done;
    if (get_buffer(args[4], &p, 3, 0, "p") != 0) goto done;
    if (get_matrix(args[5], &R, 3, 3, "R") != 0) goto done;
    if (get_buffer(args[6], &tau, n, 1, "tau") != 0) goto done;
    if (get_buffer(args[7], &wrench, 6, 1, "wrench") != 0) goto done;
    if (args[8] != Py_None && get_buffer(args[8], &R_log, 9, 1, "R_log") != 0) goto done;
    if (get_models(args[0], &models) != 0) goto done;
    const char *jb = jac.view.buf;
    const double *qd = dq.view.buf;
    double *t = twist.view.buf, *f = wrench.view.buf;
    for (int r = 0; r < 6; ++r) {
        double sum = 0.0;
        for (Py_ssize_t j = 0; j < n; ++j)
            sum += *(const double *)(jb + r * jac.view.strides[0] + j * jac.view.strides[1]) * qd[j];
        t[r] = sum;
    }
    Rotation rotation = rotation_of(&R);
    int any = models_wrench(&models, p.view.buf, rotation, t, t + 3, f);
    jt_wrench(&jac.view, f, tau.view.buf, n);
    if (R_log.held) {
        double *out = R_log.view.buf;
        for (int i = 0; i < 3; ++i)
            for (int j = 0; j < 3; ++j) out[3 * i + j] = rotation.base[i * rotation.row + j * rotation.col];
    }
    result = PyBool_FromLong(any);
done:
    release_models(&models);
    release_all(8, &R_log, &wrench, &tau, &R, &p, &twist, &jac, &dq);
    return result;
}

/* {"kind": code, "length": slots, "slots": {name: index}} of one model, from its slot table */
static PyObject *layout(int kind, int length, const char *const *names) {
    PyObject *slots = PyDict_New();
    if (slots == NULL) return NULL;
    for (int i = 0; i < length; ++i) {
        PyObject *index = PyLong_FromLong(i);
        if (index == NULL || PyDict_SetItemString(slots, names[i], index) != 0) {
            Py_XDECREF(index);
            Py_DECREF(slots);
            return NULL;
        }
        Py_DECREF(index);
    }
    PyObject *result = Py_BuildValue("{s:i,s:i,s:N}", "kind", kind, "length", length, "slots", slots);
    return result;
}

#define SLOT_NAME(name) #name,
static const char *const sponge_names[] = {SPONGE_SLOTS(SLOT_NAME)};
static const char *const cone_names[] = {CONE_SLOTS(SLOT_NAME)};
static const char *const screw_names[] = {SCREW_SLOTS(SLOT_NAME)};

static PyMethodDef methods[] = {
    {"add_friction", (PyCFunction)(void (*)(void))add_friction, METH_FASTCALL, add_friction_doc},
    {"advance", (PyCFunction)(void (*)(void))advance, METH_FASTCALL, advance_doc},
    {"drive_rows", (PyCFunction)(void (*)(void))drive_rows, METH_FASTCALL, drive_rows_doc},
    {"add_jt_wrench", (PyCFunction)(void (*)(void))add_jt_wrench, METH_FASTCALL, add_jt_wrench_doc},
    {"environment_wrench", (PyCFunction)(void (*)(void))environment_wrench, METH_FASTCALL, environment_wrench_doc},
    {"contact_substep", (PyCFunction)(void (*)(void))contact_substep, METH_FASTCALL, contact_substep_doc},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "_substep",
    "The drives' lag, friction, the semi-implicit Euler update and the contact models of the plant's sub-steps.", -1,
    methods,
};

PyMODINIT_FUNC PyInit__substep(void) {
    PyObject *m = PyModule_Create(&module);
    if (m == NULL) return NULL;
    /* ENVIRONMENT_LAYOUTS: each contact model's slot table, the one definition Python builds its arrays from */
    PyObject *layouts = Py_BuildValue("{s:N,s:N,s:N}", "sponge", layout(ENV_SPONGE, SPONGE_LENGTH, sponge_names),
                                      "cone", layout(ENV_CONE, CONE_LENGTH, cone_names), "screw",
                                      layout(ENV_SCREW, SCREW_LENGTH, screw_names));
    if (layouts == NULL || PyModule_AddObject(m, "ENVIRONMENT_LAYOUTS", layouts) != 0) {
        Py_XDECREF(layouts);
        Py_DECREF(m);
        return NULL;
    }
    if (PyModule_AddIntConstant(m, "MAX_MODELS", MAX_MODELS) != 0) {
        Py_DECREF(m);
        return NULL;
    }
    return m;
}
