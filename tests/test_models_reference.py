"""Model regressors and reference derivatives against central finite differences."""

import numpy as np
import pytest

from mas_quant_env.models import FAMILIES, AgentModel
from mas_quant_env.reference import Reference


@pytest.mark.parametrize("family", sorted(FAMILIES))
def test_df1_matches_finite_difference(family):
    fam = FAMILIES[family]
    y = np.random.default_rng(0).uniform(-3, 3, 50)
    h = 1e-6
    _, _, df1, _ = fam.regressors(y)
    fp, _, _, _ = fam.regressors(y + h)
    fm, _, _, _ = fam.regressors(y - h)
    np.testing.assert_allclose(df1, (fp - fm) / (2 * h), atol=1e-8)


def test_ship_regressors_eq41():
    f1, f2, df1, phi = FAMILIES["ship"].regressors(np.array([2.0]))
    np.testing.assert_array_equal(f1[0], [-2, 0, 0])
    np.testing.assert_array_equal(f2[0], [0, -8, -2])
    assert phi[0] == 1.0


def test_manipulator_form_matches_physics():
    """x2 = q' + (B/M) q turns M q'' + B q' + mgl sin q = u into eq. (1)."""
    B, M, mgl, u = 0.7, 2.0, 3.0, 0.4
    a = AgentModel.manipulator(B, M, mgl)
    q, qd = 0.3, -1.1
    x2 = qd + B / M * q
    f1, f2, _, phi = FAMILIES["manipulator"].regressors(np.array([q]), a.phi)
    x1dot = x2 + f1[0] @ np.array(a.theta)
    x2dot = phi[0] * u + f2[0] @ np.array(a.theta)
    qdd = (u - B * qd - mgl * np.sin(q)) / M
    assert x1dot == pytest.approx(qd)
    assert x2dot == pytest.approx(qdd + B / M * qd)


@pytest.mark.parametrize(
    "kw, msg",
    [
        (dict(family="rocket", theta=(1,)), "family"),
        (dict(family="ship", theta=(1, 2)), "3 entries"),
        (dict(family="ship", theta=(1, 2, 3), phi=0.0), "nonzero"),
        (dict(family="ship", theta=(1, np.inf, 3)), "finite"),
    ],
)
def test_agent_model_validation(kw, msg):
    with pytest.raises(ValueError, match=msg):
        AgentModel(**kw)


REFERENCES = [
    Reference.paper(),
    Reference.sinusoid(1.5, 2.0, 0.3, -0.2),
    Reference.constant(0.7),
    Reference.smooth_step(-1.0, 2.0, 1.0, 2.0),
    Reference.custom(lambda t: (np.cos(t), -np.sin(t), -np.cos(t))),
]


@pytest.mark.parametrize("ref", REFERENCES, ids=lambda r: r.kind)
def test_reference_derivatives(ref):
    t = np.linspace(0.05, 6.0, 97)
    h = 1e-5
    r, rd, rdd = ref.evaluate(t)
    rp, rdp, _ = ref.evaluate(t + h)
    rm, rdm, _ = ref.evaluate(t - h)
    np.testing.assert_allclose(rd, (rp - rm) / (2 * h), atol=1e-6)
    np.testing.assert_allclose(rdd, (rdp - rdm) / (2 * h), atol=1e-5)


def test_paper_reference_errata_e23():
    t = np.array([0.0, 0.7, 2.0])
    r, rd, rdd = Reference.paper().evaluate(t)
    np.testing.assert_allclose(r, np.sin(t) * np.cos(2 * t))
    np.testing.assert_allclose(rdd, -5 * np.sin(t) * np.cos(2 * t) - 4 * np.cos(t) * np.sin(2 * t))


def test_reference_validation():
    with pytest.raises(ValueError, match="kind"):
        Reference("square")
    with pytest.raises(ValueError, match="params"):
        Reference("sinusoid", (1.0,))
    with pytest.raises(ValueError, match="duration"):
        Reference.smooth_step(duration=0.0)
    with pytest.raises(ValueError, match="callable"):
        Reference.custom(None)
    with pytest.raises(ValueError, match="serialized"):
        REFERENCES[-1].to_dict()


@pytest.mark.parametrize("family", sorted(FAMILIES))
def test_drift_agrees_with_regressors(family):
    from mas_quant_env.models import family_drift

    fam = FAMILIES[family]
    rng = np.random.default_rng(1)
    y = rng.uniform(-3, 3, 40)
    theta = rng.uniform(-2, 2, fam.n_params)
    f1, f2, _, _ = fam.regressors(y)
    for k in range(y.size):
        d1, d2 = family_drift(fam.code, y[k], theta)
        assert d1 == pytest.approx(f1[k] @ theta, rel=1e-14, abs=1e-14)
        assert d2 == pytest.approx(f2[k] @ theta, rel=1e-14, abs=1e-14)


@pytest.mark.parametrize(
    "ref",
    REFERENCES + [Reference.sinusoid(-3.0, 40.0, 1.0, 2.0), Reference.smooth_step(2.0, -5.0, 0.5, 0.3)],
    ids=lambda r: f"{r.kind}{r.params}",
)
def test_reference_bounds_hold_and_are_nearly_reached(ref):
    """Reference.bounds() bounds (|y_r|, |y_r'|, |y_r''|) over all t; within 1 % for the
    sinusoid and smooth step (their maxima are attained), inf for a custom reference."""
    t = np.linspace(-1.0, 12.0, 200_001)
    vals = np.abs(np.stack(ref.evaluate(t)))
    b = ref.bounds()
    assert b.shape == (3,)
    if ref.kind == "custom":
        assert np.all(np.isinf(b))
        return
    assert np.all(vals.max(axis=1) <= b * (1 + 1e-12))
    if ref.kind in ("sinusoid", "smooth_step"):
        np.testing.assert_allclose(vals.max(axis=1), b, rtol=1e-2)


def test_manipulator_limits_follow_phi_range():
    from mas_quant_env.models import PHI_RANGE

    assert AgentModel.manipulator(0.0, 1.0 / PHI_RANGE[1], 0.0).phi == pytest.approx(PHI_RANGE[1])
    with pytest.raises(ValueError, match="phi"):
        AgentModel.manipulator(0.0, 1e-7, 0.0)  # phi = 1/M = 1e7
