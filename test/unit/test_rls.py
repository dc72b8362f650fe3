"""RLS with forgetting and projection, on regressions drawn like (7) summed over 8 moving samples."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gaze_control.core.estimation.regression import RegressionSample, per_inertia_from_model
from gaze_control.core.estimation.rls import ParameterBounds, RecursiveLeastSquares, RlsConfig, RlsStatus
from gaze_control.core.model import AxisModel
from gaze_msgs_py.errors import ParameterValueError

from estimation_helpers import torque_errors

TORQUE_CONSTANT = 0.51
# Pan of config/head_3c.yaml and head_5c.yaml.
PLANTS = {
    "3c": AxisModel(inertia=0.026, viscous_friction=0.05, spring=0.2, coulomb_friction=0.15, unbalance_torque=0.10),
    "5c": AxisModel(inertia=0.045, viscous_friction=0.07, spring=0.2, coulomb_friction=0.20, unbalance_torque=0.20),
}
BOUNDS = ParameterBounds(lower=AxisModel(0.005, 0.0, 0.0, 0.0, -2.0), upper=AxisModel(0.2, 1.0, 2.0, 2.0, 2.0))
SUMMED = 8  # equations per update, as ParameterEstimatorConfig.summed_samples
NOISE = 40.0  # std of a summed output [rad/s^2]: 17-bit quantisation at 1 ms


def guess(model: AxisModel) -> AxisModel:
    """Twice the inertia, 1.5 times the rest."""
    return AxisModel(2.0 * model.inertia, *(1.5 * v for v in model.as_tuple()[1:]))


def saccade_like(model: AxisModel, count: int, rng: np.random.Generator) -> list[RegressionSample]:
    """Full-current samples at speeds up to 10 rad/s and positions within +-30 deg."""
    parameters = per_inertia_from_model(model, torque_constant=TORQUE_CONSTANT)
    samples = []
    for _ in range(count):
        direction = rng.choice([-1.0, 1.0])
        speed, position = rng.uniform(0.5, 10.0), rng.uniform(-0.52, 0.52)
        current = rng.choice([-10.0, 10.0]) if rng.random() < 0.8 else rng.uniform(-10.0, 10.0)
        regressor = SUMMED * np.array([-direction * speed, -position, current, -direction, -math.cos(position)])
        samples.append(RegressionSample(float(regressor @ parameters + rng.normal(0.0, NOISE)), regressor))
    return samples


def pursuit_like(model: AxisModel, count: int, rng: np.random.Generator) -> list[RegressionSample]:
    """Constant speed, position and current: excites one direction only."""
    parameters = per_inertia_from_model(model, torque_constant=TORQUE_CONSTANT)
    regressor = SUMMED * np.array([-1.0, -0.2, 0.9, -1.0, -math.cos(0.2)])
    return [RegressionSample(float(regressor @ parameters + rng.normal(0.0, NOISE)), regressor) for _ in range(count)]


def inertia_error(rls: RecursiveLeastSquares, model: AxisModel) -> float:
    return abs(rls.model.inertia / model.inertia - 1.0)


@pytest.mark.parametrize("plant", sorted(PLANTS))
def test_converges_from_a_factor_two_guess(plant: str) -> None:
    model = PLANTS[plant]
    rls = RecursiveLeastSquares(RlsConfig(TORQUE_CONSTANT, BOUNDS), guess(model))
    outputs = [rls.update(sample) for sample in saccade_like(model, 1000, np.random.default_rng(0))]
    assert all(output.updated for output in outputs)
    assert inertia_error(rls, model) < 0.01
    assert max(torque_errors(rls.model, model)) < 0.02 * TORQUE_CONSTANT * 10.0
    assert outputs[-1].converged and not any(output.reset for output in outputs)


@pytest.mark.parametrize(
    ("outside", "field", "bound"),
    [
        (AxisModel(0.3, 0.05, 0.2, 0.15, 0.1), "inertia", 0.2),
        (AxisModel(0.026, -0.05, 0.2, 0.15, 0.1), "viscous_friction", 0.0),
        (AxisModel(0.026, 0.05, 0.2, -0.1, 0.1), "coulomb_friction", 0.0),
        (AxisModel(0.026, 0.05, 0.2, 0.15, -3.0), "unbalance_torque", -2.0),
    ],
)
def test_projection_keeps_estimates_in_the_box(outside: AxisModel, field: str, bound: float) -> None:
    rls = RecursiveLeastSquares(RlsConfig(TORQUE_CONSTANT, BOUNDS), guess(PLANTS["3c"]))
    outputs = [rls.update(sample) for sample in saccade_like(outside, 500, np.random.default_rng(1))]
    lower, upper = np.array(BOUNDS.lower.as_tuple()), np.array(BOUNDS.upper.as_tuple())
    for output in outputs:
        values = np.array(output.model.as_tuple())
        assert np.all(values >= lower - 1e-12) and np.all(values <= upper + 1e-12)
    assert any(output.projected for output in outputs)
    # The box's best fit: the violated parameter at (or, traded against a correlated one, near) its bound.
    assert getattr(rls.model, field) == pytest.approx(bound, abs=0.01)


@pytest.mark.parametrize("plant", sorted(PLANTS))
def test_no_covariance_wind_up_under_poor_excitation(plant: str) -> None:
    model, rng = PLANTS[plant], np.random.default_rng(2)
    config = RlsConfig(TORQUE_CONSTANT, BOUNDS)
    rls = RecursiveLeastSquares(config, guess(model))
    settled = [rls.update(sample) for sample in saccade_like(model, 1000, rng)][-1].covariance_trace
    pursuit = [rls.update(sample) for sample in pursuit_like(model, 20_000, rng)]
    traces = [output.covariance_trace for output in pursuit]
    # Forgetting alone would have grown P by 0.998^-20000 = 2e17: the bound caps it.
    assert max(traces) <= config.max_covariance_trace * (1.0 + 1e-9)
    assert max(traces) > 10.0 * settled
    assert inertia_error(rls, model) < 0.02
    # No burst once saccades return.
    for sample in saccade_like(model, 200, rng):
        rls.update(sample)
        assert inertia_error(rls, model) < 0.03


@pytest.mark.parametrize(("before", "after"), [("3c", "5c"), ("5c", "3c")])
def test_payload_change_is_detected_and_tracked(before: str, after: str) -> None:
    rng = np.random.default_rng(3)
    rls = RecursiveLeastSquares(RlsConfig(TORQUE_CONSTANT, BOUNDS), guess(PLANTS[before]))
    first = [rls.update(sample) for sample in saccade_like(PLANTS[before], 1500, rng)]
    second = [rls.update(sample) for sample in saccade_like(PLANTS[after], 500, rng)]
    assert not any(output.reset for output in first)
    assert any(output.reset for output in second[:100])
    assert inertia_error(rls, PLANTS[after]) < 0.01
    assert second[-1].converged


@pytest.mark.parametrize("bad", [math.nan, math.inf])
def test_invalid_samples_are_refused_without_changing_the_state(bad: float) -> None:
    model, rng = PLANTS["3c"], np.random.default_rng(4)
    rls = RecursiveLeastSquares(RlsConfig(TORQUE_CONSTANT, BOUNDS), guess(model))
    for sample in saccade_like(model, 300, rng):
        rls.update(sample)
    before = rls.model
    regressor = np.array([1.0, bad, 1.0, 1.0, 1.0])
    for sample in (RegressionSample(bad, np.ones(5)), RegressionSample(1.0, regressor)):
        output = rls.update(sample)
        assert output.status is RlsStatus.INVALID_INPUT and not output.updated
        assert rls.model == before and math.isfinite(output.covariance_trace)
    assert rls.update(saccade_like(model, 1, rng)[0]).updated


def test_an_overflowing_update_is_discarded() -> None:
    model = PLANTS["3c"]
    rls = RecursiveLeastSquares(RlsConfig(TORQUE_CONSTANT, BOUNDS), model)
    output = rls.update(RegressionSample(1e300, np.full(5, 1e200)))
    assert output.status is RlsStatus.NUMERICAL_FAILURE
    assert rls.model == model
    assert all(math.isfinite(v) for v in output.model.as_tuple())


@pytest.mark.parametrize(
    ("changes", "field"),
    [
        ({"forgetting_factor": 1.5}, "forgetting_factor"),
        ({"forgetting_factor": 0.0}, "forgetting_factor"),
        ({"initial_covariance": -1.0}, "initial_covariance"),
        ({"max_covariance_trace": 0.05}, "max_covariance_trace"),
        ({"torque_constant": math.nan}, "torque_constant"),
        ({"change_threshold": 0.5}, "change_threshold"),
        ({"change_window": 0}, "change_window"),
        ({"convergence_tolerance": 0.0}, "convergence_tolerance"),
    ],
)
def test_config_refuses_values_out_of_range(changes: dict[str, float], field: str) -> None:
    arguments = {"torque_constant": TORQUE_CONSTANT, "bounds": BOUNDS, **changes}
    with pytest.raises(ParameterValueError, match=rf"{field} = .* out of range: allowed"):
        RlsConfig(**arguments)


@pytest.mark.parametrize(
    ("lower", "upper", "field"),
    [
        (AxisModel(0.0, 0.0, 0.0, 0.0, -1.0), AxisModel(0.2, 1.0, 1.0, 1.0, 1.0), "bounds.lower.inertia"),
        (AxisModel(0.01, -0.1, 0.0, 0.0, -1.0), AxisModel(0.2, 1.0, 1.0, 1.0, 1.0), "bounds.lower.viscous_friction"),
        (AxisModel(0.01, 0.0, 0.0, 0.5, -1.0), AxisModel(0.2, 1.0, 1.0, 0.2, 1.0), "bounds.lower.coulomb_friction"),
        (AxisModel(0.01, 0.0, 0.0, 0.0, -1.0), AxisModel(0.2, math.inf, 1.0, 1.0, 1.0),
         "bounds.upper.viscous_friction"),
    ],
)
def test_bounds_refuse_an_empty_or_unphysical_box(lower: AxisModel, upper: AxisModel, field: str) -> None:
    with pytest.raises(ParameterValueError, match=rf"{field} = .* out of range"):
        ParameterBounds(lower=lower, upper=upper)


def test_an_initial_model_outside_the_box_is_refused() -> None:
    with pytest.raises(ParameterValueError, match=r"initial_model.inertia = 0.5 is out of range"):
        RecursiveLeastSquares(RlsConfig(TORQUE_CONSTANT, BOUNDS), AxisModel(0.5, 0.05, 0.2, 0.15, 0.1))
