"""The simulated plant as the model the estimators and controllers use: the truth tools judge against."""

from gaze_control.core.model import AxisModel
from gaze_sim.plant import PlantParameters


def true_model(plant: PlantParameters) -> AxisModel:
    """The AxisModel of a simulated plant (what a perfect estimator would report)."""
    return AxisModel(plant.inertia, plant.viscous_friction, plant.spring, plant.coulomb_friction,
                     plant.unbalance_torque)
