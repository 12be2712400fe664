/* The contact models at the slave's tool tip (sponge, cone, screw), compiled: the laws of
 * teleop/sim_hw/environment_*.py, whose Python classes hold each model's parameters and state in one float64
 * array laid out by the slot tables below and call these functions (see contact_models.c).
 *
 * Units and frames as in environment_base.py: tip position p [m], tip velocity v [m/s], the tool's angular
 * velocity w [rad/s], the tool's rotation R = R_world_tool, all in the world frame; the result is the wrench
 * [fx, fy, fz, mx, my, mz] [N, N m] ON the tool, world frame, about the tip.
 */
#ifndef TELEOP_CONTACT_MODELS_H
#define TELEOP_CONTACT_MODELS_H

#include <stddef.h>

/* Slot tables: X(name) per float64 of a model's array, in order. Parameters first, then state. The first two
 * slots are the same for every model: kind (one of the ENV_* codes) and in_contact (0 or 1). */
#define SURFACE_SLOTS(X)                                                                                     \
    X(kind) X(in_contact) X(stiffness) X(damping) X(damping_hc) X(mu) X(tangential_stiffness)                \
    X(tangential_damping) X(has_anchor) X(anchor_x) X(anchor_y) X(anchor_z)
#define SPONGE_SLOTS(X) SURFACE_SLOTS(X) X(center_x) X(center_y) X(top) X(half_x) X(half_y) X(bottom)
#define CONE_SLOTS(X) SURFACE_SLOTS(X) X(apex_x) X(apex_y) X(apex_z) X(height) X(cos_half) X(sin_half)
#define SCREW_SLOTS(X)                                                                                       \
    X(kind) X(in_contact) X(axis_x) X(axis_y) X(z0) X(pitch) X(head_r) X(head_r2) X(head_h) X(slot_r2)       \
    X(slot_r) X(clearance) X(slot_d) X(lead_in) X(max_turns) X(thread_torque) X(plate_z) X(k_ax) X(c_ax)     \
    X(k_lat) X(c_lat) X(k_rot) X(c_rot) X(turns) X(engaged) X(ref0) X(ref1) X(ref2) X(ref3) X(ref4) X(ref5) \
    X(twist_raw) X(phi) X(psi) X(turns_at_insertion)

#define SURFACE_ENUM(name) SURFACE_##name,
#define SPONGE_ENUM(name) SPONGE_##name,
#define CONE_ENUM(name) CONE_##name,
#define SCREW_ENUM(name) SCREW_##name,
enum { SURFACE_SLOTS(SURFACE_ENUM) SURFACE_LENGTH };
enum { SPONGE_SLOTS(SPONGE_ENUM) SPONGE_LENGTH };
enum { CONE_SLOTS(CONE_ENUM) CONE_LENGTH };
enum { SCREW_SLOTS(SCREW_ENUM) SCREW_LENGTH };

enum { ENV_SPONGE = 1, ENV_CONE = 2, ENV_SCREW = 3 };

/* A 3x3 rotation with its element strides (in doubles): R[i][j] = base[i * row + j * col]. */
typedef struct {
    const double *base;
    ptrdiff_t row, col;
} Rotation;

/* The array length of a model of this kind code, 0 for an unknown code. */
size_t contact_model_length(double kind);

/* One sub-step of one model: out (6) = its wrench on the tool; advances its state (friction anchor, the screw's
 * coupling and turns) and sets its in_contact slot. Returns in_contact. `model` has contact_model_length slots. */
int contact_model_wrench(double *model, const double p[3], Rotation R, const double v[3], const double w[3],
                         double out[6]);

#endif
