"""The open-loop baseline (nominal inverse dynamics along the reference, no measurement)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from mas_quant_baselines.evaluate import evaluate
from mas_quant_baselines.policies import OpenLoop, PDConsensus, ZeroInput

from mas_quant_env.models import MANIPULATOR, SHIP, family_drift
from mas_quant_env.tasks import get_task

#: ships and single-link manipulators (agents 0, 2, 4 ships; 1, 3, 5 manipulators)
MIXED = get_task("mixed").scenario
PAPER = get_task("paper").scenario


def _policy(scenario, **kw):
    p = OpenLoop(**kw)
    p.reset(scenario, 1)
    return p


def test_mixed_task_has_both_families():
    codes = MIXED.family_codes
    assert SHIP in codes and MANIPULATOR in codes


def test_x2_reference_derivative_matches_central_difference():
    """x2_ref' = y_r'' - (df1/dy)(y_r) y_r' theta is the time derivative of
    x2_ref = y_r' - f1(y_r) theta along the reference, for every family."""
    p = _policy(MIXED, u_max=None)
    t = np.array([0.0, 0.37, 1.3, 2.9, 5.0, 7.77])
    h = 1e-5
    _, x2d = p.x2_reference(t)
    xp, _ = p.x2_reference(t + h)
    xm, _ = p.x2_reference(t - h)
    fd = (xp - xm) / (2 * h)
    assert x2d.shape == (t.size, MIXED.n_agents)
    for code in (SHIP, MANIPULATOR):
        cols = MIXED.family_codes == code
        np.testing.assert_allclose(x2d[:, cols], fd[:, cols], rtol=0, atol=1e-8)


def test_input_keeps_nominal_plant_on_the_reference():
    """Eq. (1) with w = 0, Q(u) = u and nominal theta, from the consistent initial state and
    under the continuous-time input, gives y = y_r to ~1e-6 over 10 s (ships and manipulators)."""
    solve_ivp = pytest.importorskip("scipy.integrate").solve_ivp  # scipy: not a declared dependency
    sc = MIXED
    p = _policy(sc, u_max=None)
    n = sc.n_agents
    theta = sc.nominal_theta()
    codes = sc.family_codes
    phi = np.array([a.phi for a in sc.agents])

    def rhs(t, x):
        x1, x2 = x[:n], x[n:]
        u = p.inputs(np.array([t]))[0]
        d1, d2 = np.empty(n), np.empty(n)
        for i in range(n):  # the plant's own drift (family_drift), not the policy's regressors
            d1[i], d2[i] = family_drift(codes[i], x1[i], theta[i])
        return np.concatenate([x2 + d1, phi * u + d2])  # phi(y) = phi_i for both families

    yr0 = sc.reference.evaluate(np.zeros(1))[0][0]
    x2_0 = p.x2_reference(np.zeros(1))[0][0]
    x0 = np.concatenate([np.full(n, yr0), x2_0])
    ts = np.linspace(0.0, 10.0, 1001)
    sol = solve_ivp(rhs, (0.0, 10.0), x0, t_eval=ts, rtol=1e-11, atol=1e-12, method="DOP853")
    assert sol.success
    err = np.abs(sol.y[:n].T - sc.reference.evaluate(ts)[0][:, None])
    assert err.max() < 1e-6, err.max()
    for code in (SHIP, MANIPULATOR):  # each family is exercised, with a non-trivial input
        assert np.any(codes == code)
    assert np.abs(p.inputs(ts)).max() > 1.0


def test_task_needs_feedback():
    """On ``paper``: open loop beats zero input and loses to PD consensus."""
    pd = PDConsensus(50, 80, u_max=10)
    res = evaluate([ZeroInput(), OpenLoop(), pd], {"paper": PAPER}, [0, 1, 2], horizon=10.0, settle=5.0)
    rms = {p: res.summary[p]["paper"]["rms_error"][0] for p in res.policies}
    ol = rms["open loop (inverse dynamics)"]
    assert math.isfinite(ol)
    assert res.summary["open loop (inverse dynamics)"]["paper"]["diverged"][0] == 0.0
    assert rms[pd.name] < ol < rms["zero input"]
    desc = {d["name"]: d for d in res.settings["policies"]}["open loop (inverse dynamics)"]
    assert desc["class"] == "OpenLoop" and desc["u_max"] == 10.0 and desc["raw"] is True


@pytest.mark.parametrize("action_repeat", [1, 5])
def test_act_reads_only_the_clock(action_repeat):
    """NaN outputs, inputs and reference entries give exactly the inputs of real ones: (B, N),
    the continuous-time input at the middle of the hold interval, clipped to u_max."""
    b, n = 3, PAPER.n_agents
    p = _policy(PAPER, action_repeat=action_repeat, u_max=1.5)
    t = np.array([0.0, 0.6, 4.25])
    rng = np.random.default_rng(0)
    real = {"t": t, "y": rng.normal(size=(b, n)), "q": rng.normal(size=(b, n)), "reference": rng.normal(size=(b, n, 3))}
    nan = {"t": t.copy(), "y": np.full((b, n), np.nan), "q": np.full((b, n), np.nan)}
    nan["reference"] = np.full((b, n, 3), np.nan)
    u = p.act(None, real)
    assert u.shape == (b, n) and np.all(np.isfinite(u))
    np.testing.assert_array_equal(p.act(None, nan), u)
    mid = t + 0.5 * PAPER.dt * action_repeat
    np.testing.assert_array_equal(u, np.clip(p.inputs(mid), -1.5, 1.5))
    assert np.abs(p.inputs(mid)).max() > 1.5  # the clip is exercised


def test_nominal_theta_not_the_draw_and_bad_u_max():
    sc = get_task("uncertain").scenario  # theta drawn at every reset
    p = _policy(sc)
    np.testing.assert_array_equal(p._theta, sc.nominal_theta())
    assert OpenLoop(u_max=None).describe()["u_max"] is None
    for bad in (0.0, -1.0, float("inf"), "10", True):
        with pytest.raises(ValueError, match="u_max"):
            OpenLoop(u_max=bad)
