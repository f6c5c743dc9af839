"""Every view hands out bit-identical results to the recorded v0 rollouts (``tests/traces.py``), and
the faithful Section 4 closed loop matches its recorded digest."""

import json

import pytest
from traces import CASES, PATH, record

RECORDED = json.loads(PATH.read_text())


def test_recorded_cases_are_the_defined_ones():
    assert sorted(RECORDED) == sorted(CASES)


@pytest.mark.parametrize("case", sorted(CASES))
def test_rollout_matches_recording(case):
    got = record(case)
    changed = sorted(k for k in RECORDED[case] if got.get(k) != RECORDED[case][k])
    assert not changed, f"{case}: {changed} differ from the recorded v0 rollout"


#: SHA-256 over every array of the faithful Section 4 closed loop (3 s), recorded before the
#: compile-time changes of the kernels and unchanged by them
SECTION4_DIGESTS = {
    6.0: "da59d926a7685de76a89da1bfb707df7eafee588a80565484b76403717b0f5e4",
    10.0: "074ce175d8179ed9044015eb1e3b62ef4616548cb4fb240bfa9130ce99250ad8",
}


@pytest.mark.parametrize("tau", sorted(SECTION4_DIGESTS))
def test_section4_closed_loop_matches_its_recording(tau):
    import hashlib

    import numpy as np

    from mas_quant_env.closed_loop import simulate
    from mas_quant_env.controller import KFilterBackstepping
    from mas_quant_env.scenario import Scenario

    sc = Scenario.paper()
    r = simulate(sc, KFilterBackstepping.paper(sc, tau=tau), horizon=3.0)
    h = hashlib.sha256()
    names = sorted(k for k, v in vars(r).items() if isinstance(v, np.ndarray))
    assert {"y", "u", "q", "mu_hat", "z1", "z2", "t"} <= set(names)
    for k in names:
        h.update(k.encode())
        h.update(np.ascontiguousarray(getattr(r, k)).tobytes())
    assert h.hexdigest() == SECTION4_DIGESTS[tau], f"tau = {tau}: the closed loop's arrays changed"


#: SHA-256 over the K-filter's inputs, its per-agent terms and its state at every decision of
#: 100 VecEnv steps (the practical tuning at B = 3, the paper's at B = 2)
POLICY_DIGEST = "0a0b82da0475be13e701cb2b51c7adf11bf03bd1bcaba3a5321091713f3234e2"


def test_kfilter_policy_matches_its_recording():
    import hashlib

    import numpy as np

    from mas_quant_env.controller import KFilterBackstepping
    from mas_quant_env.vec_env import ConsensusVecEnv

    h = hashlib.sha256()
    for b, tuning in ((3, KFilterBackstepping.practical), (2, KFilterBackstepping.paper)):
        venv = ConsensusVecEnv(batch_size=b, u_max=None)
        venv.seed(0)
        venv.reset()
        ctrl = tuning(venv.scenario)
        for _ in range(100):
            a = ctrl.act(venv)
            for x in (a, ctrl.last_info, *(v for c in range(b) for v in ctrl.state(c).values())):
                h.update(np.ascontiguousarray(x).tobytes())
            venv.step(a)
    assert h.hexdigest() == POLICY_DIGEST, "the K-filter policy's inputs, terms or state changed"
