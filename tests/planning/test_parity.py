"""A fixed seed gives the same planner steps as recorded before the restructuring (issue 11)."""

import json

import numpy as np
import pytest
from parity import CASES, RECORD, plan_case


@pytest.mark.parametrize("case", CASES)
def test_planner_steps_match_the_record(case):
    want = json.loads(RECORD.read_text())[case]
    got = plan_case(case)
    # Reduction order may differ across CPUs: equal to float32 noise, not bit for bit.
    np.testing.assert_allclose(got["controls"], want["controls"], atol=2e-4, rtol=1e-4)
    np.testing.assert_allclose(got["ends"], want["ends"], atol=2e-3, rtol=1e-3)
