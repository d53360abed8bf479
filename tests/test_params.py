"""Parameter dataclasses and presets: derived values and bad input at the boundary."""

from __future__ import annotations

import dataclasses

import pytest

from tire_env.params import (
    GRAVITY,
    VEHICLES,
    BrakeParams,
    MotorParams,
    SuspensionParams,
    TireParams,
    VehicleParams,
    WheelParams,
    get_vehicle,
)


def test_presets() -> None:
    assert set(VEHICLES) == {"passenger_car", "trailer", "robot"}
    car = get_vehicle("passenger_car")
    assert car.mass == pytest.approx(375.0)
    assert car.normal_load == pytest.approx(375.0 * GRAVITY)
    assert car.tire.radius == pytest.approx(0.31)
    robot = get_vehicle("robot")
    assert robot.mass == pytest.approx(29.5 / 4)  # the paper's m_b
    assert 2 * robot.tire.radius == pytest.approx(0.254)
    assert get_vehicle("trailer").normal_load == pytest.approx(3000.0)  # Table 1, nominal
    assert get_vehicle(car) is car
    assert car.rolling_radius < car.tire.radius


def test_presets_are_frozen() -> None:
    with pytest.raises(dataclasses.FrozenInstanceError):
        get_vehicle("passenger_car").total_mass = 1.0  # type: ignore[misc]


def test_unknown_preset_lists_valid_names() -> None:
    with pytest.raises(ValueError, match="passenger_car.*robot.*trailer"):
        get_vehicle("truck")
    with pytest.raises(TypeError, match="vehicle"):
        get_vehicle(3)  # type: ignore[arg-type]


@pytest.mark.parametrize("make, field", [
    (lambda: TireParams(radius=0.0), "radius"),
    (lambda: TireParams(radius=-0.3), "radius"),
    (lambda: TireParams(vertical_stiffness=0.0), "vertical_stiffness"),
    (lambda: TireParams(tread_stiffness=-1.0), "tread_stiffness"),
    (lambda: TireParams(carcass_stiffness=float("nan")), "carcass_stiffness"),
    (lambda: TireParams(inflation_pressure=float("inf")), "inflation_pressure"),
    (lambda: TireParams(rolling_resistance=-0.01), "rolling_resistance"),
    (lambda: TireParams(radius=0.1, liner_thickness=0.2), "liner_thickness"),
    (lambda: WheelParams(inertia=0.0), "inertia"),
    (lambda: WheelParams(inertia=-1.0), "inertia"),
    (lambda: BrakeParams(max_torque=0.0), "max_torque"),
    (lambda: BrakeParams(rate_limit=-5.0), "rate_limit"),
    (lambda: MotorParams(max_power=0.0), "max_power"),
    (lambda: SuspensionParams(stiffness=-1.0), "stiffness"),
    (lambda: VehicleParams(total_mass=0.0), "total_mass"),
    (lambda: VehicleParams(total_mass=-10.0), "total_mass"),
    (lambda: VehicleParams(wheelbase=0.0), "wheelbase"),
    (lambda: VehicleParams(cg_to_front=3.0, wheelbase=2.6), "cg_to_front"),
    (lambda: VehicleParams(wheels=3), "wheels"),
    (lambda: VehicleParams(name=""), "name"),
])
def test_bad_parameter_names_the_field(make, field: str) -> None:
    with pytest.raises(ValueError, match=field) as err:
        make()
    assert "allowed" in str(err.value) or "valid" in str(err.value) or "must" in str(err.value)


def test_wrong_type_is_a_type_error() -> None:
    with pytest.raises(TypeError, match="radius"):
        TireParams(radius="big")  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="tire"):
        VehicleParams(tire=WheelParams())  # type: ignore[arg-type]


def test_replace_validates_again() -> None:
    car = get_vehicle("passenger_car")
    assert car.replace(total_mass=1600.0).mass == pytest.approx(400.0)
    with pytest.raises(ValueError, match="total_mass"):
        car.replace(total_mass=-1.0)
