"""Partitioned kinematics of ViSHaRD10: inverse function (4)-(6) for translation, q_rot_star for rotation.

Joint vector q (10,) = [q1..q10] [rad]. Its translational part q_trans (6,) = [q1, q2, q3, q4, q6, q7] is a
function of the handle position only (the inverse function); its rotational part
q_rot_star (4,) = [q5*, q8*, q9, q10] with q5* = q5 + (q1+..+q4) and q8* = q8 + (q6+q7) fixes the handle
orientation R_handle = Rz(q5*) Ry(q8*) Rx(q9) Rz(q10) (see teleop.controllers.rotational_ik) and leaves
the handle position alone. Positions are of the handle centre P in the base (world) frame [m]; the
inverse function's own coordinates are (x, y, z) = (p_x, p_y, p_z + l5v).

Everything here is pure and real-time safe: scalars through `math`, a few small result arrays.
"""

from __future__ import annotations

import math

import numpy as np

from teleop.controllers.master_params import WorkspaceParams
from teleop.controllers.robot_model import RobotModel
from teleop.controllers.rotational_ik import handle_quaternion_floats, handle_quaternion
from teleop.controllers.scalars import floats
from teleop.controllers.vishard10_structure import ViSHaRD10Geometry

HALF_PI = 0.5 * math.pi

# q_rot_star at home: q8* = q9 = 0 gives the largest manipulability of the gimbal, sqrt(2).
HOME_Q_ROT_STAR = (0.0, 0.0, 0.0, 0.0)


class ViSHaRD10Kinematics:
    """Inverse function, its Jacobian, and the split of q into translation and rotation, for one loaded model.

    The link lengths come from the model's joint placements; a model without the structure (4)-(6) needs
    raises teleop.errors.ModelError (see ViSHaRD10Geometry).
    """

    def __init__(self, robot: RobotModel, handle_role: str = "handle"):
        self.geometry = ViSHaRD10Geometry.from_model(robot, handle_role)
        g = self.geometry
        self._l1, self._l3, self._l6, self._l5v = g.l1, g.l3, g.l6, g.l5v
        self._inv_2l1 = 1.0 / (2.0 * g.l1)
        self._inv_2l3 = 1.0 / (2.0 * g.l3)
        self._inv_2l6 = 1.0 / (2.0 * g.l6)

    # --- translation: the inverse function ------------------------------------------------------------

    def _ratios(self, px: float, py: float, pz: float) -> tuple[float, float, float]:
        """(x / 2 l3, y / 2 l1, z / 2 l6) of the handle position (floats); ValueError outside the open domain where
        each is in (-1, 1)."""
        v = px * self._inv_2l3
        u = py * self._inv_2l1
        w = (pz + self._l5v) * self._inv_2l6
        if not (-1.0 < v < 1.0 and -1.0 < u < 1.0 and -1.0 < w < 1.0):
            g = self.geometry
            raise ValueError(
                f"handle position ({px:.6g}, {py:.6g}, {pz:.6g}) m (world) is outside the inverse function's domain "
                f"|x| < 2 l3 = {2 * g.l3:.6g}, |y| < 2 l1 = {2 * g.l1:.6g}, |z + l5v| < 2 l6 = {2 * g.l6:.6g} m"
            )
        return v, u, w

    def inverse_function(self, p_handle: np.ndarray) -> np.ndarray:
        """(4)-(6): handle position [m] (world, (3,)) -> q_trans = [q1, q2, q3, q4, q6, q7] [rad], shape (6,).

        ValueError outside the open domain |x| < 2 l3, |y| < 2 l1, |z + l5v| < 2 l6 (its edges are singular).
        """
        v, u, w = self._ratios(*floats(p_handle))
        q1 = math.acos(u) + HALF_PI
        q2 = math.pi - 2.0 * q1
        acv = math.acos(v)
        q6 = -math.acos(w)
        return np.array((q1, q2, acv - q1 - q2, -2.0 * acv, q6, -2.0 * q6))

    def inverse_function_jacobian(self, p_handle: np.ndarray) -> np.ndarray:
        """d(q_trans)/d(p_handle) [rad/m], shape (6, 3): q_trans' = J p'. ValueError outside the domain."""
        return self.inverse_function_and_jacobian(p_handle)[1]

    def inverse_function_and_jacobian(self, p_handle: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Both at once, sharing the work: (q_trans (6,) [rad], d(q_trans)/d(p) (6, 3) [rad/m])."""
        q, jac = self.inverse_function_and_jacobian_floats(floats(p_handle))
        return np.array(q), np.array(jac).reshape(6, 3)

    def inverse_function_and_jacobian_floats(self, p_handle) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """inverse_function_and_jacobian as floats: (q_trans, six floats [rad]; the Jacobian's 18 entries row by
        row [rad/m]). p_handle: three Python floats."""
        v, u, w = self._ratios(*p_handle)
        q1 = math.acos(u) + HALF_PI
        q2 = math.pi - 2.0 * q1
        acv = math.acos(v)
        q6 = -math.acos(w)
        # d acos(t)/dt = -1/sqrt(1 - t^2)
        a = -self._inv_2l1 / math.sqrt(1.0 - u * u)  # dq1/dy
        b = -self._inv_2l3 / math.sqrt(1.0 - v * v)  # d acos(v)/dx
        c = self._inv_2l6 / math.sqrt(1.0 - w * w)  # dq6/dz
        return ((q1, q2, acv - q1 - q2, -2.0 * acv, q6, -2.0 * q6),
                (0.0, a, 0.0, 0.0, -2.0 * a, 0.0, b, a, 0.0, -2.0 * b, 0.0, 0.0, 0.0, 0.0, c, 0.0, 0.0, -2.0 * c))

    # --- joining and splitting q ----------------------------------------------------------------------

    @staticmethod
    def assemble(q_trans: np.ndarray, q_rot_star: np.ndarray) -> np.ndarray:
        """q (10,) [rad] from q_trans (6,) and q_rot_star (4,): q5 = q5* - (q1+..+q4), q8 = q8* - (q6+q7)."""
        return np.array(ViSHaRD10Kinematics.assemble_floats(floats(q_trans), floats(q_rot_star)))

    @staticmethod
    def assemble_floats(q_trans, q_rot_star) -> tuple[float, ...]:
        """assemble as ten floats, from sequences of Python floats."""
        q1, q2, q3, q4, q6, q7 = q_trans
        q5s, q8s, q9, q10 = q_rot_star
        return q1, q2, q3, q4, q5s - (q1 + q2 + q3 + q4), q6, q7, q8s - (q6 + q7), q9, q10

    @staticmethod
    def assemble_velocity(q_trans_dot: np.ndarray, q_rot_star_dot: np.ndarray) -> np.ndarray:
        """q' (10,) [rad/s] from q_trans' (6,) and q_rot_star' (4,), the time derivative of `assemble`."""
        return ViSHaRD10Kinematics.assemble(q_trans_dot, q_rot_star_dot)

    @staticmethod
    def rotational_part(q: np.ndarray) -> np.ndarray:
        """q_rot_star = [q5 + (q1+..+q4), q8 + (q6+q7), q9, q10] [rad], shape (4,), of any q (10,)."""
        q1, q2, q3, q4, q5, q6, q7, q8, q9, q10 = floats(q)
        return np.array((q5 + q1 + q2 + q3 + q4, q8 + q6 + q7, q9, q10))

    def handle_position(self, q: np.ndarray) -> np.ndarray:
        """Forward kinematics of the handle centre P [m] (world, (3,)) for any q (10,), not only assembled ones.

        The l5h and l8 offsets cancel (l5h = l8), so P is the SCARA end plus the vertical pair rotated by
        q1+..+q5, minus l5v.
        """
        q1, q2, q3, q4, q5, q6, q7, _, _, _ = floats(q)
        l1, l3, l6 = self._l1, self._l3, self._l6
        t2 = q1 + q2
        t3 = t2 + q3
        t4 = t3 + q4
        t5 = t4 + q5
        q67 = q6 + q7
        r = l6 * (math.sin(q6) + math.sin(q67))
        return np.array(
            (
                l1 * (math.cos(q1) + math.cos(t2)) + l3 * (math.cos(t3) + math.cos(t4)) + r * math.cos(t5),
                l1 * (math.sin(q1) + math.sin(t2)) + l3 * (math.sin(t3) + math.sin(t4)) + r * math.sin(t5),
                l6 * (math.cos(q6) + math.cos(q67)) - self._l5v,
            )
        )

    def split(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """q (10,) -> (handle position [m] (world, (3,)), q_rot_star (4,) [rad]): the inverse of assemble."""
        return self.handle_position(q), self.rotational_part(q)

    @staticmethod
    def handle_quaternion(q_rot_star: np.ndarray) -> np.ndarray:
        """Handle orientation [w, x, y, z] (R_world_handle) from q_rot_star (4,)."""
        return handle_quaternion(q_rot_star)

    @staticmethod
    def measured_handle_quaternion(q: np.ndarray) -> np.ndarray:
        """handle_quaternion(rotational_part(q)) for any q (10,), on floats: the handle orientation [w, x, y, z]."""
        return np.array(ViSHaRD10Kinematics.measured_handle_quaternion_floats(floats(q)))

    @staticmethod
    def measured_handle_quaternion_floats(q) -> tuple[float, float, float, float]:
        """measured_handle_quaternion of q as ten Python floats, as four floats."""
        q1, q2, q3, q4, q5, q6, q7, q8, q9, q10 = q
        return handle_quaternion_floats(q5 + q1 + q2 + q3 + q4, q8 + q6 + q7, q9, q10)

    # --- workspace and home ---------------------------------------------------------------------------

    def workspace_centre(self) -> np.ndarray:
        """Handle position [m] (world, (3,)) at the centre of the workspace: the inverse function's zero."""
        return np.array((0.0, 0.0, -self._l5v))

    def workspace_bounds(self, ws: WorkspaceParams) -> tuple[np.ndarray, np.ndarray]:
        """The translational workspace box (lo (3,), hi (3,)) [m] in world coordinates (DESIGN.md section 5).

        |x| <= 2 l3 - margin, |y| <= 2 l1 - margin, |p_z + l5v| <= min(height / 2, 2 l6 - margin).
        ValueError if the margin leaves no box.
        """
        g = self.geometry
        hx = 2.0 * g.l3 - ws.margin_m
        hy = 2.0 * g.l1 - ws.margin_m
        hz = min(0.5 * ws.height_m, 2.0 * g.l6 - ws.margin_m)
        if not (hx > 0.0 and hy > 0.0 and hz > 0.0):
            raise ValueError(
                f"workspace margin_m = {ws.margin_m:g} m leaves no box: it must be < 2 l3 = {2 * g.l3:g}, "
                f"2 l1 = {2 * g.l1:g} and 2 l6 = {2 * g.l6:g} m"
            )
        c = -g.l5v
        return np.array((-hx, -hy, c - hz)), np.array((hx, hy, c + hz))

    def home_q(self) -> np.ndarray:
        """q (10,) [rad] with the handle at the workspace centre and q_rot_star = 0 (manipulability sqrt(2))."""
        return self.assemble(self.inverse_function(self.workspace_centre()), np.array(HOME_Q_ROT_STAR))
