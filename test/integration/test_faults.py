"""The quick cases of the fault-injection suite (`make faults` runs them all).

Real faults on the suite's own processes over real DDS, each with its rule of what must happen.
"""

from __future__ import annotations

import pytest

from gaze_control.tools import faults


@pytest.mark.parametrize("case", faults.quick_cases(), ids=lambda case: case.name)
def test_a_quick_fault_case_keeps_its_rule(domain_id: int, case: faults.Case) -> None:
    result = faults.run_case(case, domain_id)
    assert result.passed, faults.table([result], "-")
