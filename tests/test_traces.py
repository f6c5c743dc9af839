"""Every view hands out bit-identical results to the recorded v0 rollouts (``tests/traces.py``)."""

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
