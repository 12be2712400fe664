/* The arithmetic of the plant's sub-steps that is not dynamics: the drives' current lag, joint friction and the
 * semi-implicit Euler update.
 *
 * The plant's sub-step loop (teleop/sim_hw/robot_plant.py) runs ten times per 1 ms control cycle: per sub-step,
 * Pinocchio's ABA gives ddq, then the state is advanced and the next sub-step's friction is added to its torque.
 * As numpy calls on 7- or 10-element vectors that is eight calls of ~0.4 us each, mostly call overhead; here it is
 * one. The laws are those documented in drive_model.py (friction) and robot_plant.py (integrator).
 *
 * Arguments are float64 buffers (numpy arrays, C-contiguous), checked for length on every call.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <stdarg.h>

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

static PyObject *add_jt_wrench(PyObject *self, PyObject *const *args, Py_ssize_t nargs) {
    if (expect_args(nargs, 3, "add_jt_wrench(tau, jacobian, wrench)") != 0) return NULL;
    Buffer tau = {.held = 0}, wrench = {.held = 0}, jac_buffer = {.held = 0};
    Py_buffer *jac = &jac_buffer.view;
    PyObject *result = NULL;
    if (get_buffer(args[0], &tau, -1, 1, "tau") != 0) goto done;
    Py_ssize_t n = tau.view.len / 8;
    if (get_buffer(args[2], &wrench, 6, 0, "wrench") != 0) goto done;
    if (PyObject_GetBuffer(args[1], jac, PyBUF_STRIDES | PyBUF_FORMAT) != 0) goto done;  /* any strides */
    jac_buffer.held = 1;
    if (jac->ndim != 2 || jac->shape[0] != 6 || jac->shape[1] != n || jac->itemsize != 8 || jac->format == NULL ||
        strcmp(jac->format, "d") != 0) {
        PyErr_Format(PyExc_ValueError, "jacobian must be a float64 array of shape (6, %zd)", n);
        goto done;
    }
    const char *base = jac->buf;
    const double *w = wrench.view.buf;
    double *t = tau.view.buf;
    for (Py_ssize_t j = 0; j < n; ++j) {
        double sum = 0.0;
        for (int r = 0; r < 6; ++r) sum += *(const double *)(base + r * jac->strides[0] + j * jac->strides[1]) * w[r];
        t[j] += sum;
    }
    result = Py_NewRef(Py_None);
done:
    release_all(3, &jac_buffer, &wrench, &tau);
    return result;
}

static PyMethodDef methods[] = {
    {"add_friction", (PyCFunction)(void (*)(void))add_friction, METH_FASTCALL, add_friction_doc},
    {"advance", (PyCFunction)(void (*)(void))advance, METH_FASTCALL, advance_doc},
    {"drive_rows", (PyCFunction)(void (*)(void))drive_rows, METH_FASTCALL, drive_rows_doc},
    {"add_jt_wrench", (PyCFunction)(void (*)(void))add_jt_wrench, METH_FASTCALL, add_jt_wrench_doc},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "_substep", "The drives' lag, friction and the semi-implicit Euler update of the plant's sub-steps.", -1,
    methods,
};

PyMODINIT_FUNC PyInit__substep(void) { return PyModule_Create(&module); }
