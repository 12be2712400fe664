/* The contact models at the slave's tool tip, one sub-step at a time (see contact_models.h for the frames, and
 * the Python modules environment_sponge.py, environment_cone.py and environment_screw.py for the geometry each
 * model describes).
 *
 * Two laws every contact shares.
 *
 * Normal force at penetration depth d >= 0 [m] growing at d' [m/s] (d' > 0 going in):
 *     f_n = max(0, k d + (c_kv + c_hc d) d')
 * k [N/m] the stiffness, c_kv [N s/m] Kelvin-Voigt damping, c_hc [N s/m^2] Hunt-Crossley damping (damping that
 * grows with depth, so the force starts from zero at impact). The clamp is what keeps a contact from pulling the
 * tool back when it leaves the surface faster than the spring relaxes: contacts never pull.
 *
 * Tangential friction is a spring-slider: while the tip sticks, an anchor on the surface holds it with a
 * tangential spring k_t and damper c_t; when that force would exceed mu f_n the anchor slides along so the force
 * stays mu f_n (Coulomb). Unlike a velocity-regularised Coulomb law it sticks truly at rest and has no velocity
 * threshold, and its stiffness is bounded, so it is as stable at the plant's rate as the normal contact. The
 * anchor is set at the first sub-step in contact and released when the contact ends.
 *
 * The arithmetic is done in the order of the expressions written here, in double precision, without fused
 * multiply-adds (setup.py builds with -ffp-contract=off), so a run is bit-for-bit repeatable across builds.
 */
#include "contact_models.h"

#include <math.h>

#define PI 3.141592653589793
#define TWO_PI 6.283185307179586

static double normal_force(double depth, double depth_rate, double k, double c_kv, double c_hc) {
    double f = k * depth + (c_kv + c_hc * depth) * depth_rate;
    return f > 0.0 ? f : 0.0;
}

static double rot(Rotation R, int i, int j) { return R.base[i * R.row + j * R.col]; }

static void zero6(double out[6]) {
    for (int i = 0; i < 6; ++i) out[i] = 0.0;
}

/* --- sponge and cone: a solid touched at a point through its nearest surface ------------------------------ */

/* The spring-slider friction force f (3) on a tip at p moving at v, on a surface of unit normal n with normal
 * force fn; advances the anchor of model m (surface slots). */
static void friction_force(double *m, const double p[3], const double v[3], const double n[3], double fn,
                           double f[3]) {
    if (m[SURFACE_has_anchor] == 0.0) {
        m[SURFACE_has_anchor] = 1.0;
        m[SURFACE_anchor_x] = p[0], m[SURFACE_anchor_y] = p[1], m[SURFACE_anchor_z] = p[2];
        f[0] = f[1] = f[2] = 0.0;
        return;
    }
    double sx = p[0] - m[SURFACE_anchor_x], sy = p[1] - m[SURFACE_anchor_y], sz = p[2] - m[SURFACE_anchor_z];
    double sn = sx * n[0] + sy * n[1] + sz * n[2];
    sx = sx - sn * n[0], sy = sy - sn * n[1], sz = sz - sn * n[2];  /* tangential stretch of the spring */
    double vn = v[0] * n[0] + v[1] * n[1] + v[2] * n[2];
    double k = m[SURFACE_tangential_stiffness], c = m[SURFACE_tangential_damping];
    double fx = -(k * sx + c * (v[0] - vn * n[0]));
    double fy = -(k * sy + c * (v[1] - vn * n[1]));
    double fz = -(k * sz + c * (v[2] - vn * n[2]));
    double limit = m[SURFACE_mu] * fn;
    double f2 = fx * fx + fy * fy + fz * fz;
    if (f2 > limit * limit) {
        /* slide: scale to the Coulomb limit and move the anchor so the spring alone carries it */
        double scale = limit / sqrt(f2);
        fx = fx * scale, fy = fy * scale, fz = fz * scale;
        m[SURFACE_anchor_x] = p[0] + fx / k, m[SURFACE_anchor_y] = p[1] + fy / k, m[SURFACE_anchor_z] = p[2] + fz / k;
    }
    f[0] = fx, f[1] = fy, f[2] = fz;
}

/* depth [m] and outward normal n of a tip inside the sponge's block (top and four sides), 0 outside */
static int sponge_surface(const double *m, const double p[3], double *depth, double n[3]) {
    double dx = p[0] - m[SPONGE_center_x], dy = p[1] - m[SPONGE_center_y];
    double d = m[SPONGE_top] - p[2];
    if (d <= 0.0 || p[2] <= m[SPONGE_bottom]) return 0;
    double side_x = m[SPONGE_half_x] - fabs(dx), side_y = m[SPONGE_half_y] - fabs(dy);
    if (side_x <= 0.0 || side_y <= 0.0) return 0;
    n[0] = n[1] = n[2] = 0.0;
    if (d <= side_x && d <= side_y) {
        *depth = d, n[2] = 1.0;
    } else if (side_x <= side_y) {
        *depth = side_x, n[0] = dx > 0.0 ? 1.0 : -1.0;
    } else {
        *depth = side_y, n[1] = dy > 0.0 ? 1.0 : -1.0;
    }
    return 1;
}

/* depth [m] and outward normal of a tip inside the cone's lateral surface (apex up), 0 outside; on the axis
 * itself the radial direction is taken as +x */
static int cone_surface(const double *m, const double p[3], double *depth, double n[3]) {
    double z_rel = p[2] - m[CONE_apex_z];
    if (z_rel >= 0.0 || z_rel <= -m[CONE_height]) return 0;
    double dx = p[0] - m[CONE_apex_x], dy = p[1] - m[CONE_apex_y];
    double r = sqrt(dx * dx + dy * dy);
    double cos_a = m[CONE_cos_half], sin_a = m[CONE_sin_half];
    double s = r * cos_a + z_rel * sin_a;  /* signed distance to the surface, < 0 inside */
    if (s >= 0.0) return 0;
    *depth = -s;
    if (r > 1e-12) {
        double k = cos_a / r;
        n[0] = k * dx, n[1] = k * dy;
    } else {
        n[0] = cos_a, n[1] = 0.0;
    }
    n[2] = sin_a;
    return 1;
}

static void surface_leave(double *m) {
    m[SURFACE_in_contact] = 0.0;
    m[SURFACE_has_anchor] = 0.0;
}

static int surface_wrench(double *m, int hit, double depth, const double n[3], const double p[3],
                          const double v[3], double out[6]) {
    zero6(out);
    if (!hit) {
        surface_leave(m);
        return 0;
    }
    m[SURFACE_in_contact] = 1.0;
    double fn = normal_force(depth, -(v[0] * n[0] + v[1] * n[1] + v[2] * n[2]), m[SURFACE_stiffness],
                             m[SURFACE_damping], m[SURFACE_damping_hc]);
    out[0] = fn * n[0], out[1] = fn * n[1], out[2] = fn * n[2];
    if (m[SURFACE_mu] > 0.0) {
        double t[3];
        friction_force(m, p, v, n, fn, t);
        out[0] = out[0] + t[0], out[1] = out[1] + t[1], out[2] = out[2] + t[2];
    }
    return 1;
}

/* --- the screw: peg in the head's slot, thread friction, bottoming out ------------------------------------- */

/* Advance the tool-slot torsional spring and the thread; returns the environment's moment on the tool about z. */
static double screw_twist_reaction(double *m, Rotation R, double wz) {
    double r00 = rot(R, 0, 0), r01 = rot(R, 0, 1), r02 = rot(R, 0, 2);
    double r10 = rot(R, 1, 0), r11 = rot(R, 1, 1), r12 = rot(R, 1, 2);
    if (m[SCREW_engaged] == 0.0) {  /* inserted afresh: the tool's orientation now is the reference */
        m[SCREW_engaged] = 1.0;
        m[SCREW_ref0] = r00, m[SCREW_ref1] = r01, m[SCREW_ref2] = r02;
        m[SCREW_ref3] = r10, m[SCREW_ref4] = r11, m[SCREW_ref5] = r12;
        m[SCREW_twist_raw] = m[SCREW_phi] = m[SCREW_psi] = 0.0;
        m[SCREW_turns_at_insertion] = m[SCREW_turns];
    }
    double a00 = m[SCREW_ref0], a01 = m[SCREW_ref1], a02 = m[SCREW_ref2];
    double a10 = m[SCREW_ref3], a11 = m[SCREW_ref4], a12 = m[SCREW_ref5];
    /* twist about z of R R_ref^T: atan2(m10 - m01, m00 + m11) = 2 atan2(q_z, q_w) of that rotation */
    double raw = atan2((r10 * a00 + r11 * a01 + r12 * a02) - (r00 * a10 + r01 * a11 + r02 * a12),
                       (r00 * a00 + r01 * a01 + r02 * a02) + (r10 * a10 + r11 * a11 + r12 * a12));
    double d = raw - m[SCREW_twist_raw];
    if (d > PI) d -= TWO_PI;
    else if (d < -PI) d += TWO_PI;
    m[SCREW_twist_raw] = raw;
    double phi = m[SCREW_phi] + d;
    m[SCREW_phi] = phi;
    double k = m[SCREW_k_rot], tau_f = m[SCREW_thread_torque];
    double tau = k * (phi - m[SCREW_psi]) + m[SCREW_c_rot] * wz;
    if (tau > tau_f || tau < -tau_f) {
        double limited = tau > 0.0 ? tau_f : -tau_f;
        double psi = phi - limited / k;
        double turns = m[SCREW_turns_at_insertion] - psi / TWO_PI;
        if (turns > m[SCREW_max_turns]) {
            /* bottomed out: the screw stops, the spring stands against it */
            turns = m[SCREW_max_turns];
            psi = (m[SCREW_turns_at_insertion] - turns) * TWO_PI;
            tau = k * (phi - psi) + m[SCREW_c_rot] * wz;
        } else {
            tau = limited;
        }
        m[SCREW_psi] = psi;
        m[SCREW_turns] = turns;
    }
    return -tau;
}

static int screw_wrench(double *m, const double p[3], Rotation R, const double v[3], const double w[3],
                        double out[6]) {
    double dx = p[0] - m[SCREW_axis_x], dy = p[1] - m[SCREW_axis_y];
    double r2 = dx * dx + dy * dy;
    double z_top = m[SCREW_z0] - m[SCREW_pitch] * m[SCREW_turns];
    double k_ax = m[SCREW_k_ax], c_ax = m[SCREW_c_ax];
    zero6(out);
    if (p[2] < z_top && r2 < m[SCREW_slot_r2]) {  /* inserted in the slot */
        m[SCREW_in_contact] = 1.0;
        double insertion = z_top - p[2];
        double ramp = insertion < m[SCREW_lead_in] ? insertion / m[SCREW_lead_in] : 1.0;
        double wall = m[SCREW_slot_r] - ramp * (m[SCREW_slot_r] - m[SCREW_clearance]);
        double r = sqrt(r2);
        if (r > wall) {  /* against the socket's wall: pushed back toward the axis */
            double nx = dx / r, ny = dy / r;
            double fn = normal_force(r - wall, v[0] * nx + v[1] * ny, m[SCREW_k_lat], m[SCREW_c_lat], 0.0);
            out[0] = -fn * nx, out[1] = -fn * ny;
        }
        double depth = insertion - m[SCREW_slot_d];
        if (depth > 0.0) out[2] = normal_force(depth, -v[2], k_ax, c_ax, 0.0);
        out[5] = screw_twist_reaction(m, R, w[2]);
        return 1;
    }
    m[SCREW_engaged] = 0.0;
    if (r2 < m[SCREW_head_r2] && z_top - m[SCREW_head_h] < p[2] && p[2] < z_top) {  /* on the head */
        m[SCREW_in_contact] = 1.0;
        double depth_top = z_top - p[2];
        double r = sqrt(r2);
        double depth_side = m[SCREW_head_r] - r;
        if (depth_top <= depth_side) {
            out[2] = normal_force(depth_top, -v[2], k_ax, c_ax, 0.0);
        } else {
            double nx = dx / r, ny = dy / r;
            double fn = normal_force(depth_side, -(v[0] * nx + v[1] * ny), k_ax, c_ax, 0.0);
            out[0] = fn * nx, out[1] = fn * ny;
        }
        return 1;
    }
    if (p[2] < m[SCREW_plate_z]) {  /* on the work piece around the head */
        m[SCREW_in_contact] = 1.0;
        out[2] = normal_force(m[SCREW_plate_z] - p[2], -v[2], k_ax, c_ax, 0.0);
        return 1;
    }
    m[SCREW_in_contact] = 0.0;
    return 0;
}

/* --- dispatch ----------------------------------------------------------------------------------------------- */

size_t contact_model_length(double kind) {
    if (kind == ENV_SPONGE) return SPONGE_LENGTH;
    if (kind == ENV_CONE) return CONE_LENGTH;
    if (kind == ENV_SCREW) return SCREW_LENGTH;
    return 0;
}

int contact_model_wrench(double *model, const double p[3], Rotation R, const double v[3], const double w[3],
                         double out[6]) {
    if (model[0] == ENV_SCREW) return screw_wrench(model, p, R, v, w, out);
    double depth = 0.0, n[3] = {0.0, 0.0, 0.0};
    /* the geometry first: it sets depth and n, which surface_wrench then reads */
    int hit = model[0] == ENV_SPONGE ? sponge_surface(model, p, &depth, n) : cone_surface(model, p, &depth, n);
    return surface_wrench(model, hit, depth, n, p, v, out);
}
