"""After a reset the RLS does not lower J before it has seen both signs of the current (rls.py docstring)."""

from __future__ import annotations

import math

import numpy as np

from gaze_control.core.estimation.regression import RegressionSample, per_inertia_from_model
from gaze_control.core.estimation.rls import ParameterBounds, RecursiveLeastSquares, RlsConfig, RlsOutput
from gaze_control.core.model import AxisModel

TORQUE_CONSTANT = 0.51
PLANT_3C = AxisModel(inertia=0.026, viscous_friction=0.05, spring=0.2, coulomb_friction=0.15, unbalance_torque=0.10)
BOUNDS = ParameterBounds(lower=AxisModel(0.005, 0.0, 0.0, 0.0, -2.0), upper=AxisModel(0.2, 1.0, 2.0, 2.0, 2.0))
SUMMED = 8
NOISE = 40.0  # std of a summed output [rad/s^2]: 17-bit quantisation at 1 ms


def regressions(model: AxisModel, count: int, rng: np.random.Generator, *, current: float | None = None,
                push: float = 0.0) -> list[RegressionSample]:
    """Windows of (7) moving forwards at full current (either sign, or `current`), with `push` [N m] along."""
    parameters = per_inertia_from_model(model, torque_constant=TORQUE_CONSTANT)
    samples = []
    for _ in range(count):
        speed, position = rng.uniform(0.5, 10.0), rng.uniform(-0.52, 0.52)
        amps = current if current is not None else float(rng.choice([-10.0, 10.0]))
        regressor = SUMMED * np.array([-speed, -position, amps, -1.0, -math.cos(position)])
        output = float(regressor @ parameters) + SUMMED * push / model.inertia + rng.normal(0.0, NOISE)
        samples.append(RegressionSample(output, regressor))
    return samples


def converged_rls(rng: np.random.Generator) -> RecursiveLeastSquares:
    rls = RecursiveLeastSquares(RlsConfig(TORQUE_CONSTANT, BOUNDS), PLANT_3C)
    for sample in regressions(PLANT_3C, 1000, rng):
        rls.update(sample)
    return rls


def test_a_push_during_the_acceleration_resets_without_lowering_the_inertia() -> None:
    rng = np.random.default_rng(0)
    rls = converged_rls(rng)
    before = rls.model.inertia
    pushed: list[RlsOutput] = [rls.update(s) for s in regressions(PLANT_3C, 60, rng, current=10.0, push=1.0)]
    assert any(output.reset for output in pushed)
    # Uncapped, J_hat fell to 0.84 of its value (the reset at update 4); the updates before it move J little.
    assert min(output.model.inertia for output in pushed) >= 0.99 * before
    # The push went into the other parameters instead: the model still fits the pushed data.
    assert pushed[-1].prediction_error < 3.0 * NOISE


def test_the_cap_ends_at_the_other_sign_of_the_current_and_a_lighter_payload_is_learnt() -> None:
    rng = np.random.default_rng(1)
    rls = converged_rls(rng)
    before = rls.model.inertia
    lighter = AxisModel(0.5 * PLANT_3C.inertia, *PLANT_3C.as_tuple()[1:])
    outputs = [rls.update(s) for s in regressions(lighter, 60, rng, current=10.0)]
    assert any(output.reset for output in outputs)
    assert rls.model.inertia >= 0.98 * before  # uncapped: 0.52
    for sample in regressions(lighter, 400, rng):
        rls.update(sample)
    assert abs(rls.model.inertia / lighter.inertia - 1.0) < 0.02


def test_a_heavier_payload_is_not_capped() -> None:
    rng = np.random.default_rng(2)
    rls = converged_rls(rng)
    heavier = AxisModel(2.0 * PLANT_3C.inertia, *PLANT_3C.as_tuple()[1:])
    outputs = [rls.update(s) for s in regressions(heavier, 60, rng, current=10.0)]
    assert any(output.reset for output in outputs)
    assert rls.model.inertia > 1.3 * PLANT_3C.inertia
