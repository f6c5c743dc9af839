"""Agent model families in the output-feedback form of eq. (1).

Each agent obeys (eq. 1)::

    x1' = x2 + f1(y) theta + w1
    x2' = phi(y) Q(u) + f2(y) theta + w2,      y = x1

A *model family* fixes the known functions f1, f2 (1 x s regressors), phi (never zero) and
df1/dy; the parameter vector theta (unknown to the controller) belongs to each agent. Families
with different s can be mixed in one scenario: every regressor is padded with zeros to the
largest s, and theta with zeros to the same length.

The formulas live in two compiled functions: :func:`regressors_into` (the rows f1, f2, df1, used
by the reference controller and the public :meth:`ModelFamily.regressors`) and
:func:`family_drift` (the products f1 theta, f2 theta, the plant's hot path); a test checks that
they agree. Adding a family means adding a branch to both.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._checks import choice, mapping, num, real, real_array
from ._compile import njit

SHIP = 0
MANIPULATOR = 1


@njit(cache=True, inline="always")
def regressors_into(code, y, phi_gain, out, r, f1, f2, df1, s):
    """Fill ``out[r, f1:f1+s]``, ``out[r, f2:f2+s]``, ``out[r, df1:df1+s]`` with f1(y), f2(y),
    df1/dy (length-s rows, zero padded) and return phi(y), without making views (the
    controller's message rows, :meth:`ModelFamily.regressors`).

    ``phi_gain`` is the agent's constant input gain (1 for the ship, 1/M for the manipulator).
    """
    for k in range(s):
        out[r, f1 + k] = 0.0
        out[r, f2 + k] = 0.0
        out[r, df1 + k] = 0.0
    if code == SHIP:
        # eq. (41), errata E19: f1 = [-y, 0, 0], f2 = [0, -y^3, -y], f1' = [-1, 0, 0]
        out[r, f1] = -y
        out[r, f2 + 1] = -y * y * y
        out[r, f2 + 2] = -y
        out[r, df1] = -1.0
    else:  # MANIPULATOR: q'' = -(B/M) q' - (mgl/M) sin q + u/M, x2 = q' + (B/M) q
        out[r, f1] = -y
        out[r, f2 + 1] = -np.sin(y)
        out[r, df1] = -1.0
    return phi_gain


@njit(cache=True, borrow=True)
def ship_drift(y, theta0, theta1, theta2):
    """(f1(y) theta, f2(y) theta) of the ship, eq. (41)."""
    return -y * theta0, -y * y * y * theta1 - y * theta2


@njit(cache=True, borrow=True)
def manipulator_drift(y, theta0, theta1):
    """(f1(y) theta, f2(y) theta) of the single-link manipulator."""
    return -y * theta0, -np.sin(y) * theta1


@njit(cache=True, inline="always")
def family_drift(code, y, theta):
    """(f1(y) theta, f2(y) theta) without forming the regressor rows: the plant's hot path.

    Must agree with :func:`regressors_into` (checked by a test).
    """
    if code == SHIP:
        return ship_drift(y, theta[0], theta[1], theta[2])
    return manipulator_drift(y, theta[0], theta[1])


@njit(cache=True)
def _regressors_array(code, y, phi_gain, s):
    n = y.shape[0]
    rows = np.empty((n, 3 * s))  # f1 | f2 | df1
    phi = np.empty(n)
    for k in range(n):
        phi[k] = regressors_into(code, y[k], phi_gain, rows, k, 0, s, 2 * s, s)
    return rows[:, :s].copy(), rows[:, s : 2 * s].copy(), rows[:, 2 * s :].copy(), phi


@dataclass(frozen=True)
class ModelFamily:
    """A known structure (f1, f2, phi) shared by agents of one kind."""

    name: str
    code: int
    n_params: int
    param_names: tuple[str, ...]

    def regressors(self, y, phi_gain=1.0):
        """Evaluate f1, f2, df1/dy (shape ``y.shape + (s,)``) and phi (shape of ``y``)."""
        y = np.asarray(y, dtype=np.float64)
        f1, f2, df1, phi = _regressors_array(self.code, y.ravel(), float(phi_gain), self.n_params)
        shape = y.shape + (self.n_params,)
        return f1.reshape(shape), f2.reshape(shape), df1.reshape(shape), phi.reshape(y.shape)


FAMILIES = {
    "ship": ModelFamily("ship", SHIP, 3, ("Omega", "M", "l")),
    "manipulator": ModelFamily("manipulator", MANIPULATOR, 2, ("B/M", "mgl/M")),
}


#: largest abs(theta_k) of an agent model
MAX_THETA = 1e6
#: allowed abs(phi): the constant input gain of eq. (1) (never 0)
PHI_RANGE = (1e-6, 1e6)


@dataclass(frozen=True)
class AgentModel:
    """One agent: its family, its (unknown to the controller) theta and its input gain phi.

    Use the constructors :meth:`ship` and :meth:`manipulator` for physical parameters.

    Parameters
    ----------
    family : str
        A key of :data:`FAMILIES`.
    theta : sequence of float
        The family's ``n_params`` real parameters, each with ``|theta_k| <= MAX_THETA``.
    phi : float
        Constant input gain, ``PHI_RANGE[0] <= |phi| <= PHI_RANGE[1]`` (phi(y) != 0, eq. 1).
    """

    family: str
    theta: tuple[float, ...]
    phi: float = 1.0

    def __post_init__(self):
        choice(self.family, "AgentModel.family", FAMILIES)
        fam = FAMILIES[self.family]
        arr = real_array(self.theta, "AgentModel.theta", ndim=1)
        if arr.shape != (fam.n_params,):
            raise ValueError(
                f"AgentModel.theta for family {self.family!r} must have {fam.n_params} entries "
                f"{fam.param_names}, got {arr.size}"
            )
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"AgentModel.theta must be finite, got {arr.tolist()}")
        if np.any(np.abs(arr) > MAX_THETA):
            raise ValueError(
                f"AgentModel.theta entries must be in [-{num(MAX_THETA)}, {num(MAX_THETA)}] "
                f"(MAX_THETA), got {arr.tolist()}"
            )
        phi = real(self.phi, "AgentModel.phi")
        if phi == 0.0:
            raise ValueError(f"AgentModel.phi must be finite and nonzero (phi(y) != 0, eq. 1), got {phi}")
        if not PHI_RANGE[0] <= abs(phi) <= PHI_RANGE[1]:
            raise ValueError(
                f"AgentModel.phi must satisfy {num(PHI_RANGE[0])} <= |phi| <= "
                f"{num(PHI_RANGE[1])} (PHI_RANGE), got {phi:g}"
            )
        object.__setattr__(self, "theta", tuple(float(v) for v in arr))
        object.__setattr__(self, "phi", phi)

    @property
    def family_spec(self) -> ModelFamily:
        return FAMILIES[self.family]

    @classmethod
    def ship(cls, omega: float, m: float, l: float) -> AgentModel:
        """Ship course model (40): y'' + Omega y' + M y^3 + l y = Q(u)."""
        return cls(
            "ship", tuple(real(v, f"AgentModel.ship {k}") for k, v in (("omega", omega), ("m", m), ("l", l))), 1.0
        )

    @classmethod
    def manipulator(cls, damping: float, inertia: float, gravity: float) -> AgentModel:
        """Single-link manipulator: M q'' + B q' + mgl sin q = u.

        ``damping`` is B, ``inertia`` is M (> 0), ``gravity`` is m g l. In the form of eq. (1):
        x2 = q' + (B/M) q, theta = [B/M, mgl/M], f1 = [-y, 0], f2 = [0, -sin y], phi = 1/M.
        """
        damping = real(damping, "AgentModel.manipulator damping")
        inertia = real(inertia, "AgentModel.manipulator inertia", 0.0, low_open=True)
        gravity = real(gravity, "AgentModel.manipulator gravity")
        return cls("manipulator", (damping / inertia, gravity / inertia), 1.0 / inertia)

    def to_dict(self) -> dict:
        return {"family": self.family, "theta": list(self.theta), "phi": self.phi}

    @classmethod
    def from_dict(cls, d: dict) -> AgentModel:
        """Inverse of :meth:`to_dict`: keys ``family``, ``theta`` and (optional) ``phi``."""
        d = mapping(d, "AgentModel", ("family", "theta", "phi"), required=("family", "theta"))
        return cls(**d)
