"""Inverse dynamics as a CasADi function, from a ``pinocchio.Model``.

``pinocchio.casadi`` is used when it is importable. The PyPI wheel (``pin``) does not
ship it, so otherwise the recursive Newton-Euler algorithm is written here in CasADi
from the model's own joint placements, joint axes, inertias and gravity, in
Pinocchio's conventions: spatial motion ``(v, w)`` and force ``(f, n)`` in each joint's
local frame. CasADi then gives exact derivatives.

The planner's coordinates are one number per degree of freedom: a joint angle or
slide. A continuous (unbounded revolute) joint, which Pinocchio stores as
``(cos, sin)``, is planned as an unbounded angle and converted here, at the dynamics
boundary (:func:`pinocchio_configuration`). :data:`JOINT_TYPES` is the one list of the
joint types the planner handles.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

__all__ = ["inverse_dynamics", "as_inverse_dynamics", "robot_joints", "inertia_diagonal",
           "JOINT_TYPES", "joint_coordinates", "pinocchio_configuration", "check_joints",
           "Dynamics", "torque_along", "torques"]

_AXES = {"X": (1.0, 0.0, 0.0), "Y": (0.0, 1.0, 0.0), "Z": (0.0, 0.0, 1.0)}

#: Pinocchio joint models the planner handles: ``(kind, axis or None, continuous)``;
#: ``None`` reads the axis from the joint ("unaligned" joints)
JOINT_TYPES = {
    "JointModelRX": ("R", _AXES["X"], False),
    "JointModelRY": ("R", _AXES["Y"], False),
    "JointModelRZ": ("R", _AXES["Z"], False),
    "JointModelRevoluteUnaligned": ("R", None, False),
    "JointModelRUBX": ("R", _AXES["X"], True),
    "JointModelRUBY": ("R", _AXES["Y"], True),
    "JointModelRUBZ": ("R", _AXES["Z"], True),
    "JointModelRevoluteUnboundedUnaligned": ("R", None, True),
    "JointModelPX": ("P", _AXES["X"], False),
    "JointModelPY": ("P", _AXES["Y"], False),
    "JointModelPZ": ("P", _AXES["Z"], False),
    "JointModelPrismaticUnaligned": ("P", None, False),
}


def _joint_kind(joint):
    """('R' | 'P', unit axis, continuous) of a supported 1-DoF joint."""
    name = joint.shortname()
    if name not in JOINT_TYPES:
        raise ValueError(f"joint type {name} is not supported (1-DoF revolute, continuous or "
                         "prismatic joints only).")
    kind, axis, continuous = JOINT_TYPES[name]
    if axis is None:
        axis = np.asarray(joint.extract().axis, dtype=float).ravel()
    return kind, np.asarray(axis, dtype=float), continuous


def check_joints(model, source="`model`"):
    """Raise ``ValueError`` naming the joints the planner cannot handle."""
    bad = [(model.names[i], j.shortname()) for i, j in enumerate(model.joints)
           if i > 0 and j.shortname() not in JOINT_TYPES]
    if bad:
        raise ValueError(f"{source}: the planner handles 1-DoF revolute, continuous and "
                         f"prismatic joints only; unsupported: {bad}.")
    if model.nv == 0:
        raise ValueError(f"{source}: the model has no moving joints.")
    return model


def joint_coordinates(model):
    """For each velocity coordinate: ``(index in Pinocchio's q, continuous)``."""
    out = [None] * model.nv
    for joint in list(model.joints)[1:]:
        _, _, continuous = _joint_kind(joint)
        out[joint.idx_v] = (joint.idx_q, continuous)
    return out


def pinocchio_configuration(model, q):
    """Pinocchio's configuration vector (nq,) from the planner's coordinates (nv,), or
    (N, nq) from (N, nv): a continuous joint's angle becomes its ``(cos, sin)``.

    Examples
    --------
    >>> import numpy as np, jerkocp as jk
    >>> model = jk.robots.load("ur5")
    >>> jk.dynamics.pinocchio_configuration(model, np.zeros(6)).shape
    (6,)
    """
    q = np.asarray(q, dtype=float)
    out = np.zeros(q.shape[:-1] + (model.nq,))
    for k, (iq, continuous) in enumerate(joint_coordinates(model)):
        if continuous:
            out[..., iq] = np.cos(q[..., k])
            out[..., iq + 1] = np.sin(q[..., k])
        else:
            out[..., iq] = q[..., k]
    return out


def _rotation(axis, angle):
    """Rodrigues' rotation about a unit ``axis`` (numpy) by a symbolic ``angle``."""
    K = ca.DM([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return ca.DM.eye(3) + ca.sin(angle) * K + (1 - ca.cos(angle)) * ca.mtimes(K, K)


def _rnea_expression(model, q, v, a):
    """tau (nv,) as an SX expression of q, v, a."""
    njoints = model.njoints
    vel = [None] * njoints  # (lin, ang) in local frames
    acc = [None] * njoints
    frc = [None] * njoints
    placements = [None] * njoints
    g = np.asarray(model.gravity.linear, dtype=float)
    zero = ca.SX.zeros(3)
    vel[0] = (zero, zero)
    acc[0] = (ca.SX(-g), zero)  # gravity as a fictitious base acceleration
    subspace = [None] * njoints
    for i in range(1, njoints):
        joint = model.joints[i]
        kind, axis, _ = _joint_kind(joint)
        k = joint.idx_v
        qi, vi, ai = q[k], v[k], a[k]
        M = model.jointPlacements[i]
        R0 = ca.DM(np.asarray(M.rotation))
        p0 = ca.DM(np.asarray(M.translation))
        u = ca.DM(axis)
        if kind == "R":
            R = ca.mtimes(R0, _rotation(axis, qi))
            p = p0
            S = (ca.DM.zeros(3), u)
        else:
            R = R0
            p = p0 + ca.mtimes(R0, u) * qi
            S = (u, ca.DM.zeros(3))
        placements[i] = (R, p)  # parent <- child
        subspace[i] = S
        parent = model.parents[i]
        # the parent's motion seen in this joint's frame: inverse SE3 action
        pv, pw = vel[parent]
        pa, pal = acc[parent]
        Rt = R.T
        w_c = ca.mtimes(Rt, pw)
        v_c = ca.mtimes(Rt, pv - ca.cross(p, pw))
        al_c = ca.mtimes(Rt, pal)
        a_c = ca.mtimes(Rt, pa - ca.cross(p, pal))
        vl, vw = v_c + S[0] * vi, w_c + S[1] * vi
        vel[i] = (vl, vw)
        # a_i = X a_parent + S qdd + v_i x (S qd)
        sl, sw = S[0] * vi, S[1] * vi
        cross_l = ca.cross(vw, sl) + ca.cross(vl, sw)
        cross_w = ca.cross(vw, sw)
        acc[i] = (a_c + S[0] * ai + cross_l, al_c + S[1] * ai + cross_w)
        # f_i = I a_i + v_i x* I v_i  (Pinocchio's inertia: mass, lever c, I about c)
        Y = model.inertias[i]
        m = float(Y.mass)
        c = ca.DM(np.asarray(Y.lever))
        Ic = ca.DM(np.asarray(Y.inertia))

        def inertia_times(lin, ang, m=m, c=c, Ic=Ic):
            fl = m * (lin - ca.cross(c, ang))
            return fl, ca.mtimes(Ic, ang) + ca.cross(c, fl)

        fa_l, fa_w = inertia_times(*acc[i])
        hv_l, hv_w = inertia_times(vl, vw)
        frc[i] = [fa_l + ca.cross(vw, hv_l),
                  fa_w + ca.cross(vw, hv_w) + ca.cross(vl, hv_l)]
    tau = [None] * model.nv
    for i in range(njoints - 1, 0, -1):
        fl, fw = frc[i]
        S = subspace[i]
        tau[model.joints[i].idx_v] = ca.dot(S[0], fl) + ca.dot(S[1], fw)
        parent = model.parents[i]
        if parent > 0:
            R, p = placements[i]
            pfl = ca.mtimes(R, fl)
            pfw = ca.mtimes(R, fw) + ca.cross(p, pfl)
            frc[parent][0] = frc[parent][0] + pfl
            frc[parent][1] = frc[parent][1] + pfw
    return ca.vertcat(*tau)


def inverse_dynamics(model) -> ca.Function:
    """``casadi.Function("rnea", [q, v, a], [tau])`` for a ``pinocchio.Model``.

    Equal to ``pinocchio.rnea(model, data, pinocchio_configuration(model, q), v, a)``,
    with ``q`` one coordinate per degree of freedom (a continuous joint's angle);
    CasADi differentiates it exactly. Uses ``pinocchio.casadi`` when available, else
    the recursive Newton-Euler algorithm built here from the model's placements, axes
    and inertias (1-DoF revolute, continuous and prismatic joints).

    Examples
    --------
    >>> import numpy as np, pinocchio as pin, jerkocp as jk
    >>> model = jk.robots.load("ur5")
    >>> rnea = jk.inverse_dynamics(model)
    >>> q, v, a = np.full(6, 0.3), np.full(6, -0.2), np.full(6, 0.5)
    >>> ref = pin.rnea(model, model.createData(), q, v, a)
    >>> bool(np.allclose(np.asarray(rnea(q, v, a)).ravel(), ref, rtol=1e-12, atol=1e-12))
    True
    """
    for attr in ("nq", "nv", "joints", "jointPlacements", "inertias", "parents"):
        if not hasattr(model, attr):
            raise TypeError("`model` must be a pinocchio.Model.")
    check_joints(model)
    q = ca.SX.sym("q", model.nv)
    v = ca.SX.sym("v", model.nv)
    a = ca.SX.sym("a", model.nv)
    tau = _casadi_pinocchio(model, q, v, a)
    if tau is None:
        tau = _rnea_expression(model, q, v, a)
    return ca.Function("rnea", [q, v, a], [tau], ["q", "v", "a"], ["tau"])


def _casadi_pinocchio(model, q, v, a):
    """tau from ``pinocchio.casadi`` when the installed Pinocchio has it, else None."""
    try:
        import pinocchio.casadi as cpin  # not in the PyPI wheels
    except ImportError:
        return None
    cmodel = cpin.Model(model)
    cdata = cmodel.createData()
    parts = []
    for k, (_, continuous) in enumerate(joint_coordinates(model)):
        parts += [ca.cos(q[k]), ca.sin(q[k])] if continuous else [q[k]]
    return cpin.rnea(cmodel, cdata, ca.vertcat(*parts), v, a)


def as_inverse_dynamics(robot, m):
    """A CasADi function ``(q, v, a) -> tau`` of ``m`` joints from ``robot``."""
    if robot is None:
        return None
    if isinstance(robot, ca.Function):
        fn = robot
    elif hasattr(robot, "nv") and hasattr(robot, "joints"):  # a pinocchio.Model
        fn = inverse_dynamics(robot)
    elif callable(robot):
        q, v, a = (ca.SX.sym(s, m) for s in "qva")
        try:
            fn = ca.Function("rnea", [q, v, a], [robot(q, v, a)])
        except Exception as exc:  # noqa: BLE001 - user code; say which argument failed
            raise TypeError(f"`robot` callable failed on CasADi symbols: {exc}") from exc
    else:
        raise TypeError("`robot` must be a pinocchio.Model, a casadi.Function "
                        "(q, v, a) -> tau, or a callable on CasADi symbols.")
    if fn.n_in() != 3 or fn.n_out() != 1:
        raise ValueError("`robot` must map (q, v, a) to tau: 3 inputs and 1 output.")
    sizes = [fn.size1_in(k) * fn.size2_in(k) for k in range(3)] + [fn.numel_out(0)]
    if len(set(sizes)) != 1:
        raise ValueError(f"`robot` inputs and output have sizes {sizes}; they must agree.")
    if sizes[0] != m:
        raise ValueError(f"`robot` has {sizes[0]} joints but the boundary data has {m}.")
    return fn


def robot_joints(robot):
    if robot is None:
        return None
    if isinstance(robot, ca.Function):
        return robot.numel_in(0)
    if hasattr(robot, "nv") and hasattr(robot, "joints"):
        return int(robot.nv)
    return None


def inertia_diagonal(rnea, q):
    """Diagonal of the joint-space inertia ``M(q)`` from inverse dynamics alone:
    ``M e_k = rnea(q, 0, e_k) - rnea(q, 0, 0)``."""
    m = q.size
    zero = np.zeros(m)
    g = np.asarray(rnea(q, zero, zero)).ravel()
    eye = np.eye(m)
    cols = np.asarray(rnea.map(m)(np.tile(q[:, None], m), np.zeros((m, m)), eye))
    return np.diag(cols) - g


class Dynamics:
    """Numeric inverse dynamics ``tau (m, N)`` from ``(q, v, a)`` (m, N) arrays, from a
    CasADi ``rnea`` function; picklable (it travels as CasADi's serialization)."""

    def __init__(self, rnea):
        self.rnea = rnea
        self._maps = {}

    def __call__(self, q, v, a):
        N = q.shape[1]
        fn = self._maps.get(N)
        if fn is None:
            if len(self._maps) > 16:
                self._maps.clear()
            fn = self._maps[N] = self.rnea.map(N)
        return np.asarray(fn(q, v, a))

    def at(self, q, v, a):
        """Torques (m,) at one instant."""
        return self(np.reshape(q, (-1, 1)), np.reshape(v, (-1, 1)), np.reshape(a, (-1, 1)))[:, 0]

    def __getstate__(self):
        return {"rnea": self.rnea.serialize()}

    def __setstate__(self, state):
        import casadi as ca

        self.rnea = ca.Function.deserialize(state["rnea"])
        self._maps = {}


def torque_along(dynamics, traj, instants):
    """Torques (N, m) along ``traj`` at ``instants``."""
    q, v, a = (np.atleast_2d(traj(instants, k).T) for k in range(3))
    if traj.c.ndim == 2:
        q, v, a = q.reshape(1, -1), v.reshape(1, -1), a.reshape(1, -1)
    return np.asarray(dynamics(q, v, a)).T


def torques(robot, trajectory, t):
    """Joint torques (N, n_dof) of ``robot`` (a ``pinocchio.Model``, a CasADi inverse
    dynamics or a callable, as for ``JerkProblem``) along ``trajectory`` at times ``t``.

    Examples
    --------
    >>> import numpy as np, jerkocp as jk
    >>> s = jk.minimize_jerk(np.linspace(0, 2, 21), np.zeros(6), np.ones(6))
    >>> jk.dynamics.torques(jk.robots.load("ur5"), s, [0.0, 1.0]).shape
    (2, 6)
    """
    from ._validation import as_array

    traj_m = 1 if trajectory.c.ndim == 2 else trajectory.c.shape[2]
    fn = as_inverse_dynamics(robot, traj_m)
    if fn is None:
        raise ValueError("`robot` is required.")
    return torque_along(Dynamics(fn), trajectory, np.atleast_1d(as_array(t, "t")))
