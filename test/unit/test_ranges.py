"""One table of ranges per config: the cores check it, the node schemas are built from it."""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence

import pytest

from gaze_control.core.control.hybrid import HYBRID_RANGES, HybridConfig
from gaze_control.core.estimation.kalman import KALMAN_RANGES, KalmanConfig
from gaze_control.core.estimation.parameter_estimation import ESTIMATOR_RANGES, ParameterEstimatorConfig
from gaze_control.core.estimation.rls import RLS_RANGES, ParameterBounds, RlsConfig
from gaze_control.core.model import MODEL_RANGES, AxisModel
from gaze_control.nodes.controller_schema import SCHEMA as CONTROLLER_SCHEMA
from gaze_control.nodes.estimator_schema import PARAMETER_ESTIMATOR_SCHEMA, STATE_ESTIMATOR_SCHEMA
from gaze_msgs_py.errors import ParameterValueError
from gaze_msgs_py.parameters import ParameterSpec
from gaze_msgs_py.ranges import Range
from gaze_sim.plant import PLANT_RANGES, PlantParameters
from gaze_sim.schema import SCHEMA as SIM_SCHEMA

BOUNDS = ParameterBounds(lower=AxisModel(0.005, 0.0, 0.0, 0.0, -2.0), upper=AxisModel(0.2, 1.0, 2.0, 2.0, 2.0))
INITIAL = AxisModel(0.05, 0.1, 0.3, 0.2, 0.1)
PLANT = {"inertia": 0.026, "viscous_friction": 0.05, "spring": 0.2, "coulomb_friction": 0.15,
         "unbalance_torque": 0.1, "torque_constant": 0.51}

# Each core config: its table, a constructor taking one changed field, and the node schema built from it
# (with the schema's name of each field: per joint, or under another name).
Case = tuple[Mapping[str, Range], Callable[[str, object], object], Sequence[ParameterSpec], Callable[[str], str]]
CASES: dict[str, Case] = {
    "hybrid": (HYBRID_RANGES, lambda name, value: HybridConfig(**{name: value}), CONTROLLER_SCHEMA,
               lambda name: {"delay_samples": "actuation_delay"}.get(name, name)),
    "kalman": (KALMAN_RANGES, lambda name, value: KalmanConfig(**{"torque_constant": 0.51, name: value}),
               STATE_ESTIMATOR_SCHEMA, lambda name: f"pan.{name}"),
    "rls": (RLS_RANGES, lambda name, value: RlsConfig(**{"torque_constant": 0.51, "bounds": BOUNDS, name: value}),
            PARAMETER_ESTIMATOR_SCHEMA, lambda name: f"pan.{name}"),
    "parameter_estimator": (ESTIMATOR_RANGES, lambda name, value: ParameterEstimatorConfig(
        INITIAL, RlsConfig(0.51, BOUNDS), **{name: value}), PARAMETER_ESTIMATOR_SCHEMA, lambda name: f"pan.{name}"),
    "plant": (PLANT_RANGES, lambda name, value: PlantParameters(**{**PLANT, name: value}), SIM_SCHEMA,
              lambda name: f"pan.{name}"),
}


def beyond(allowed: Range) -> float:
    """A value just past the upper end of the range (past the lower end for unbounded ones)."""
    if allowed.high is not None:
        return allowed.high + 1 if allowed.integer else allowed.high * 1.5 + 1.0
    assert allowed.low is not None
    return allowed.low - 1 if allowed.integer else allowed.low - 1.0


def allowed_part(error: pytest.ExceptionInfo[ParameterValueError]) -> str:
    return str(error.value).partition(" is out of range: allowed ")[2]


@pytest.mark.parametrize("case", sorted(CASES))
def test_a_schema_range_and_the_core_check_come_from_one_entry(case: str) -> None:
    table, make, schema, schema_name = CASES[case]
    specs = {spec.name: spec for spec in schema}
    in_schema = [name for name in table if schema_name(name) in specs]
    assert in_schema, f"no field of the {case} table is a parameter"
    for name in in_schema:
        spec, allowed = specs[schema_name(name)], table[name]
        assert spec.range == allowed, name
        value = beyond(allowed)
        with pytest.raises(ParameterValueError, match=rf"^{name} = ") as core_error:
            make(name, value)
        with pytest.raises(ParameterValueError, match=rf"^{spec.name} = ") as schema_error:
            spec.check(value)
        assert allowed_part(core_error) == allowed_part(schema_error) == str(allowed), name


def test_the_model_parameters_have_one_range_for_guesses_bounds_and_the_plant() -> None:
    specs = {spec.name: spec for spec in (*PARAMETER_ESTIMATOR_SCHEMA, *SIM_SCHEMA)}
    for name, allowed in MODEL_RANGES.items():
        assert PLANT_RANGES[name] is allowed
        for prefix in ("pan.initial.", "pan.lower.", "pan.upper.", "pan."):
            spec = specs[prefix + name]
            assert spec.range == allowed
    with pytest.raises(ParameterValueError, match=r"^bounds.upper.spring = 200.0 is out of range: allowed \[0, 100\]"):
        ParameterBounds(lower=BOUNDS.lower, upper=AxisModel(0.2, 1.0, 200.0, 2.0, 2.0))


@pytest.mark.parametrize(
    ("allowed", "text", "inside", "outside"),
    [
        (Range(1e-6, math.pi, "rad"), "[1e-06, 3.14159] rad", [1e-6, 1, math.pi], [0.0, 4.0, math.nan, math.inf]),
        (Range(0.0, 1.0, low_open=True, high_open=True), "(0, 1)", [0.5], [0.0, 1.0]),
        (Range(0.0, None, "N m", low_open=True), "> 0 N m", [1e300], [0.0, -1.0, math.inf]),
        (Range(1, None, "samples", integer=True), "integers in >= 1 samples", [1, 10**9], [0, 1.5, 2.0, True]),
        (Range(None, 2.0), "<= 2", [-1e300, 2.0], [2.5, -math.inf]),
    ],
)
def test_a_range_says_what_it_allows(allowed: Range, text: str, inside: list[float], outside: list[object]) -> None:
    assert str(allowed) == text
    assert all(allowed.contains(value) for value in inside)
    assert not any(allowed.contains(value) for value in outside)
    with pytest.raises(ParameterValueError, match=rf"^x = {outside[0]!r} is out of range: allowed "):
        allowed.check("x", outside[0])


def test_a_parameter_range_is_closed() -> None:
    with pytest.raises(ValueError, match="a parameter range is closed"):
        ParameterSpec.ranged("gain", 0.5, "a gain", Range(0.0, 1.0, low_open=True))
