"""Hysteresis quantizer of eq. (2) (errata E1) and Remark 3 (errata E2), plus static quantizers."""

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st
from numba import njit

from mas_quant_env.quantizer import (
    HYSTERESIS,
    MAX_TABLE_LEVELS,
    UNIFORM,
    HysteresisQuantizer,
    IdentityQuantizer,
    LogarithmicQuantizer,
    QuantizerSpec,
    UniformQuantizer,
    bracket_table,
    hysteresis_bracketed,
    level_table,
    quantize,
    quantize_tabled,
    remark3_decomposition,
)

RHO, EPS = 0.2, 0.6
DELTA = (1 - EPS) / (1 + EPS)  # 0.25
Q1, Q1BAR, Q2, Q2BAR = 0.2, 0.25, 1 / 3, 1.25 / 3


def q_once(u, prev, rho=RHO, eps=EPS):
    q = HysteresisQuantizer(rho, eps)
    q.reset(np.array([prev]))
    return float(q(np.array([u]))[0])


# (u, Q^-, expected): every branch of eq. (2)
CASES = [
    (0.0, 0.0, 0.0),  # dead zone, u = 0
    (0.1, 0.0, 0.0),  # 0 <= u <= q1/(1+delta)
    (0.16, Q1, 0.0),  # u = q1/(1+delta): still 0 whatever the memory
    (0.18, 0.0, 0.0),  # q1/(1+delta) < u < q1 with Q^- = 0
    (0.18, Q1, Q1),  # same u, Q^- >= q1: falling branch keeps q1
    (0.18, -Q1, 0.0),  # negative memory treated as 0 (E1)
    (0.2, 0.0, Q1),  # u = q1 on the rising branch
    (0.25, 0.0, Q1),  # q1 <= u < q1/(1-delta), Q^- <= q1
    (0.25, Q1BAR, Q1BAR),  # q1 < u <= q1/(1-delta), Q^- >= (1+delta) q1
    (0.27, 0.0, Q1BAR),  # q1/(1-delta) <= u < q2, Q^- <= (1+delta) q1
    (0.27, Q2, Q2),  # q2/(1+delta) < u <= q2, Q^- >= q2
    (0.3, Q1BAR, Q1BAR),
    (0.35, 0.0, Q2),  # next level, rising
    (0.35, Q2BAR, Q2BAR),  # next level, falling
    (0.5, 0.0, Q2BAR),  # q2/(1-delta) <= u < q3
    (0.35, 10.0, Q2BAR),  # far higher memory falls to the branch's top value
    (-0.25, 0.0, -Q1),  # u < 0 mirrors u ...
    (-0.25, -Q1BAR, -Q1BAR),  # ... and the memory
    (-0.18, -Q1, -Q1),
    (-0.1, -Q1, 0.0),
]


@pytest.mark.parametrize("u, prev, expected", CASES)
def test_case_table(u, prev, expected):
    assert q_once(u, prev) == pytest.approx(expected, rel=1e-12, abs=0)


def test_hysteresis_loop_rising_then_falling():
    q = HysteresisQuantizer(RHO, EPS)
    path = [0.1, 0.18, 0.2, 0.25, 0.3, 0.35, 0.3, 0.25, 0.2, 0.18, 0.15]
    out = [float(q(np.array(u))) for u in path]
    expected = [0, 0, Q1, Q1, Q1BAR, Q2, Q2, Q1BAR, Q1, Q1, 0]
    np.testing.assert_allclose(out, expected, rtol=1e-12, atol=0)


def test_unbounded_levels():
    q = HysteresisQuantizer(RHO, EPS)
    big = 1e6
    out = float(q(np.array(big)))
    assert 1 - DELTA <= out / big <= 1.0 + 1e-12


def test_array_interface_memory_and_reset():
    q = HysteresisQuantizer()
    u = np.array([[0.18, 0.25], [-0.3, 0.0]])
    first = q(u)
    assert first.shape == u.shape
    np.testing.assert_array_equal(q.memory, first)
    q(np.full((2, 2), 0.2))
    with pytest.raises(ValueError, match="shape"):
        q(np.zeros(3))
    q.reset()
    assert q.memory is None
    np.testing.assert_array_equal(q(u), first)


@pytest.mark.parametrize(
    "kw, msg",
    [({"rho": 0.0}, "rho"), ({"rho": -1.0}, "rho"), ({"epsilon": 0.0}, "epsilon"), ({"epsilon": 1.0}, "epsilon")],
)
def test_bad_parameters(kw, msg):
    with pytest.raises(ValueError, match=msg):
        HysteresisQuantizer(**{"rho": 0.2, "epsilon": 0.6, **kw})


def test_spec_validation():
    with pytest.raises(ValueError, match="kind"):
        QuantizerSpec(kind="mu-law")
    with pytest.raises(ValueError, match="step"):
        QuantizerSpec(kind="uniform", step=0.0)


def test_static_quantizers():
    np.testing.assert_array_equal(UniformQuantizer(0.5)(np.array([0.2, 0.25, -0.74, 1.3])), [0.0, 0.5, -0.5, 1.5])
    np.testing.assert_array_equal(IdentityQuantizer()(np.array([0.123, -4.5])), [0.123, -4.5])
    log = LogarithmicQuantizer(RHO, EPS)
    # q_l/(1+delta) < |u| <= q_l/(1-delta) -> q_l; no memory
    np.testing.assert_allclose(
        log(np.array([0.1, 0.17, 0.26, 0.27, -0.3, 0.45])), [0, Q1, Q1, Q2, -Q2, 5 / 9], rtol=1e-12
    )
    np.testing.assert_allclose(
        log(np.array([0.1, 0.17, 0.26, 0.27, -0.3, 0.45])), [0, Q1, Q1, Q2, -Q2, 5 / 9], rtol=1e-12
    )


# ---------------------------------------------------------------- properties
params = st.tuples(st.floats(0.01, 5.0), st.floats(0.05, 0.95))
inputs = st.floats(-1e4, 1e4, allow_nan=False)


@st.composite
def level(draw, rho, eps):
    """A value of the level set U = {0, +-q_l, +-(1+delta) q_l}."""
    if draw(st.booleans()) and draw(st.booleans()):
        return 0.0
    l = draw(st.integers(1, 12))
    ql = rho * eps ** (1 - l)
    v = ql * (1 + (1 - eps) / (1 + eps)) if draw(st.booleans()) else ql
    return v if draw(st.booleans()) else -v


def in_level_set(v, rho, eps):
    if v == 0:
        return True
    delta = (1 - eps) / (1 + eps)
    for base in (abs(v), abs(v) / (1 + delta)):
        l = 1 + np.log(base / rho) / np.log(1 / eps)
        if l > 0.5 and abs(l - round(l)) < 1e-9:
            return True
    return False


@settings(max_examples=300, deadline=None)
@given(params.flatmap(lambda p: st.tuples(st.just(p), inputs, level(*p))))
def test_output_in_level_set_and_remark3(args):
    (rho, eps), u, prev = args
    out = q_once(u, prev, rho, eps)
    assert in_level_set(out, rho, eps)
    psi1, psi2 = remark3_decomposition(u, out, rho)
    lam = 2 * eps / (1 + eps)
    assert psi1 >= lam * (1 - 1e-12)  # Remark 3 / errata E2: Psi1 >= 2 eps/(1+eps)
    assert abs(psi2) <= rho * (1 + 1e-12)


@settings(max_examples=300, deadline=None)
@given(params.flatmap(lambda p: st.tuples(st.just(p), inputs, level(*p))))
def test_symmetry(args):
    (rho, eps), u, prev = args
    assert q_once(-u, -prev, rho, eps) == -q_once(u, prev, rho, eps)


@settings(max_examples=200, deadline=None)
@given(params.flatmap(lambda p: st.tuples(st.just(p), inputs, level(*p))))
def test_constant_input_is_idempotent(args):
    (rho, eps), u, prev = args
    q = HysteresisQuantizer(rho, eps)
    q.reset(np.array([prev]))
    first = q(np.array([u]))
    for _ in range(3):
        np.testing.assert_array_equal(q(np.array([u])), first)


def reference_hysteresis(u, prev, rho, eps):
    """Independent pure-Python transcription of errata E1 (lo/hi branch tables)."""
    delta = (1 - eps) / (1 + eps)
    q = lambda l: rho * eps ** (1 - l)  # noqa: E731
    v, s = abs(u), np.sign(u)
    m = max(s * prev, 0.0)
    lo = 0.0
    if v >= q(1):
        l = 1
        while q(l + 1) <= v:
            l += 1
        lo = q(l) if v < q(l) / (1 - delta) else (1 + delta) * q(l)
    hi = 0.0
    if v > q(1) / (1 + delta):
        l = 1
        while q(l + 1) / (1 + delta) < v:
            l += 1
        hi = q(l) if v <= q(l) else (1 + delta) * q(l)
    return s * min(max(m, lo), hi)


@settings(max_examples=500, deadline=None)
@given(params.flatmap(lambda p: st.tuples(st.just(p), st.floats(-1e3, 1e3), level(*p))))
@example(((1.0, 0.2), 15.0, 0.0))  # u on the edge q_2/(1-delta) = 15, which the reference rounds up
def test_matches_independent_transcription_of_e1(args):
    (rho, eps), u, prev = args
    out = q_once(u, prev, rho, eps)
    # Within rounding of a branch edge the two transcriptions may round the edge differently: there the
    # output must be the reference's value on one side of the edge or the other.
    below, above = (reference_hysteresis(u * (1 + k * 1e-13), prev, rho, eps) for k in (-1, 1))
    allowed = [reference_hysteresis(u, prev, rho, eps)] + ([below, above] if below != above else [])
    assert any(out == pytest.approx(ref, rel=1e-12, abs=0) for ref in allowed), (out, allowed)


@pytest.mark.parametrize("u", [1.7e308, -1.7976931348623157e308, 1e300])
def test_largest_finite_inputs(u):
    for q in (HysteresisQuantizer(RHO, EPS), LogarithmicQuantizer(RHO, EPS)):
        out = float(q(np.array(u)))
        assert np.isfinite(out) and np.sign(out) == np.sign(u)
        assert 1 - DELTA - 1e-12 <= out / u <= 1 / (1 - DELTA) + 1e-12


@pytest.mark.parametrize(
    "rho, eps, u",
    [
        (0.2, 1e-17, 1.0),
        (1e-300, 0.5, 1e300),
        (1e-12, 1e-6, 1e308),
        (0.2, 1e-6, np.nextafter(0.2 * (1 + 1e-6) / 2e-6, np.inf)),
    ],
)
def test_extreme_parameters_keep_remark3(rho, eps, u):
    for q in (HysteresisQuantizer(rho, eps), LogarithmicQuantizer(rho, eps)):
        out = float(q(np.array(u)))
        assert np.isfinite(out)
    out = q_once(u, 0.0, rho, eps)
    psi1, psi2 = remark3_decomposition(u, out, rho)
    assert psi1 >= 2 * eps / (1 + eps) * (1 - 1e-14) and abs(psi2) <= rho


@njit
def _tabled_once(u, prev, rho, eps, levels):
    return quantize_tabled(HYSTERESIS, u, prev, rho, eps, levels)


@settings(max_examples=500, deadline=None)
@given(
    st.floats(1e-6, 1e3),
    st.floats(1e-3, 1.0 - 1e-9, exclude_max=True),
    st.floats(-1.7e308, 1.7e308, allow_nan=False),
    st.floats(-1.7e308, 1.7e308, allow_nan=False),
    st.booleans(),
)
def test_level_table_gives_the_formula_bit_for_bit(rho, eps, u, prev, near_levels):
    """The core's tabled quantizer equals eq. (2)'s formula, also beyond a truncated table
    (eps near 1 has more levels than MAX_TABLE_LEVELS) and on the level values themselves."""
    levels = level_table(HYSTERESIS, rho, eps)
    assert 1 <= levels.size <= MAX_TABLE_LEVELS
    if near_levels:  # land on a level, a (1+delta) level or a branch boundary
        k = int(abs(u)) % levels.size
        delta = (1 - eps) / (1 + eps)
        u = np.copysign(
            [levels[k], (1 + delta) * levels[k], levels[k] / (1 + delta), levels[k] * (1 + eps) / (2 * eps)][
                int(abs(prev)) % 4
            ],
            u,
        )
        prev = np.copysign(levels[int(abs(prev)) % levels.size], prev)
    assert _tabled_once(u, prev, rho, eps, levels) == quantize(HYSTERESIS, u, prev, rho, eps)


@njit
def _bracketed_once(u, prev, rho, eps, levels, table):
    q, exact = hysteresis_bracketed(
        u, prev, rho, levels, table.start, table.top, table.raised, table.shift, table.first, table.dead
    )
    return q if exact else quantize_tabled(HYSTERESIS, u, prev, rho, eps, levels)


@settings(max_examples=500, deadline=None)
@given(
    st.floats(1e-6, 1e3),
    st.floats(1e-3, 1.0 - 1e-9, exclude_max=True),
    st.floats(-1.7e308, 1.7e308, allow_nan=False),
    st.floats(-1.7e308, 1.7e308, allow_nan=False),
    st.integers(0, 3),
)
def test_bracket_table_gives_the_formula_bit_for_bit(rho, eps, u, prev, where):
    """The simulation core's branch-free quantizer (level bracket from the float bits of |u|,
    eq. (2) as selects) equals eq. (2)'s formula, on levels, branch boundaries and their
    neighbouring floats, for any memory."""
    levels = level_table(HYSTERESIS, rho, eps)
    table = bracket_table(HYSTERESIS, rho, eps, levels)
    if table.start.size:  # every bucket holds at most one level boundary
        assert table.start.min() >= 1 and table.start.max() <= levels.size - 1
    if where:  # a level, a (1 + delta) level or a branch boundary, give or take one float
        k = int(abs(u)) % levels.size
        delta = (1 - eps) / (1 + eps)
        v = [levels[k], (1 + delta) * levels[k], levels[k] / (1 + delta), levels[k] * (1 + eps) / (2 * eps)][
            int(abs(prev)) % 4
        ]
        u = np.copysign([np.nextafter(v, 0.0), v, np.nextafter(v, np.inf)][where - 1], u)
        prev = np.copysign(levels[int(abs(prev)) % levels.size], prev)
    assert _bracketed_once(u, prev, rho, eps, levels, table) == quantize(HYSTERESIS, u, prev, rho, eps)


def test_bracket_table_covers_the_default_quantizer_and_refuses_others():
    levels = level_table(HYSTERESIS, 0.2, 0.6)
    table = bracket_table(HYSTERESIS, 0.2, 0.6, levels)
    assert table.start.size > 1000  # inputs up to ~1e308 take the branch-free path
    assert table.dead == 0.2 / (1.0 + (1.0 - 0.6) / (1.0 + 0.6))  # q1 / (1 + delta), as in eq. (2)
    for u in (np.nan, np.inf, -np.inf, 1.7e308):
        q, exact = hysteresis_bracketed(u, 0.0, 0.2, levels, *table)
        assert not exact or q == quantize(HYSTERESIS, u, 0.0, 0.2, 0.6)
    assert bracket_table(UNIFORM, 0.1, 0.0, np.zeros(0)).start.size == 0
