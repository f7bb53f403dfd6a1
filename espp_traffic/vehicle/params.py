"""Vehicle parameter sets: one per vehicle class, each number with its source.

The paper evaluates five CarSim vehicle classes (Sec. VI-A: sedan, full-size
SUV, large van, full-size pickup, cargo truck) but publishes only the D-class
sedan's geometry (Table I: ``l_f`` 1.232 m, ``l_r`` 1.468 m, width 1.6 m,
``R_min`` 6.12 m, ``omega_max`` 4.9). Every other number comes from public
data named beside it; where no public figure exists the approximation used is
named instead.

Sources
-------
[RAJ]  Rajamani, *Vehicle Dynamics and Control*, 2nd ed., ch. 3 (m 1573 kg,
       Iz 2873 kg m^2, 80,000 N/rad per tyre).
[AD14] Althoff & Dolan, "Online verification of automated road vehicles using
       reachability analysis", IEEE T-RO 2014 (Cadillac SRX: m 2278 kg,
       lf 1.292 m, lr 1.515 m, Iz 3210 kg m^2, 108,000 N/rad per axle).
[CRVM] CommonRoad vehicle models, parameters_vehicle3.yaml (VW Vanagon:
       m 1478.9 kg, Iz 2473.1, lf 1.1508, lr 1.3211, 4.569 x 1.844 m,
       h_cg 0.748 m) and the MF tyre (R_w 0.344 m, I_w 1.7 kg m^2).
[MF]   Pacejka, *Tyre and Vehicle Dynamics*: the commonly quoted dry-tarmac
       Magic Formula coefficients B 10, C 1.9, D 1, E 0.97.
[IZ]   Yaw inertia approximated as ``Iz = m * lf * lr`` (dynamic index 1),
       Milliken & Milliken, *Race Car Vehicle Dynamics*, sec. 5.3; used where
       no published Iz exists.
[SPEC] Manufacturer's published dimensions and kerb-to-kerb turning circle
       (``R_min`` = half the circle): Ford F-150 2021 SuperCrew 5.5 ft
       (wheelbase 3.683 m, 5.89 x 2.03 m, turning circle 14.6 m, kerb
       2,200-2,500 kg); Isuzu N-series 7.5 t box truck (wheelbase 4.475 m,
       ~7.5 x 2.2 m, turning circle ~16 m).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

G_MPS2 = 9.81


@dataclass(frozen=True, slots=True)
class TyreParams:
    """Magic Formula coefficients ``y = D sin(C atan(B x - E (B x - atan(B x))))``.

    ``D`` is ``mu * F_z`` at run time, so only the shape factors are stored.
    ``*_x`` apply to longitudinal slip ratio, ``*_y`` to slip angle (rad).
    Default: the commonly quoted dry-tarmac set [MF] for both directions.
    """

    b_x: float = 10.0
    c_x: float = 1.9
    e_x: float = 0.97
    b_y: float = 10.0
    c_y: float = 1.9
    e_y: float = 0.97

    def __post_init__(self) -> None:
        for name in ("b_x", "c_x", "b_y", "c_y"):
            if getattr(self, name) <= 0.0:
                raise ValueError(f"{name}: must be positive, got {getattr(self, name)}")
        for name in ("e_x", "e_y"):
            if not -10.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"{name}: must lie in [-10, 1], got {getattr(self, name)}")


@dataclass(frozen=True, slots=True)
class VehicleParams:
    """Single-track vehicle parameters (SI units).

    Wheel inertia and brake torque are per axle (two wheels lumped).
    """

    name: str
    mass_kg: float
    yaw_inertia_kgm2: float
    lf_m: float
    lr_m: float
    length_m: float
    width_m: float
    h_cg_m: float
    r_min_m: float
    omega_max: float = 4.9  # paper Table I (D-class sedan); used for all classes
    wheel_radius_m: float = 0.344  # [CRVM]
    wheel_inertia_kgm2: float = 2 * 1.7  # per axle, [CRVM] 1.7 kg m^2 per wheel
    max_steer_rad: float = 0.5  # road-wheel angle limit of the actuator
    max_steer_rate_radps: float = 1.5  # = paper Table II Delta u_max / T_s
    brake_front_share: float = 0.7  # typical front/rear brake-force split
    brake_buildup_s: float = 0.2  # typical brake build-up (accident-reconstruction practice)
    tyre_front: TyreParams = field(default_factory=TyreParams)
    # Rear B_y 12 instead of 10: the rear tyres carry less load per tyre and a
    # tyre's cornering stiffness per unit load falls with load (load
    # sensitivity), so the rear axle is stiffer per newton; this gives the
    # sedan an understeer gradient of about 0.5 deg/g, mildly understeering as
    # production cars are. Equal coefficients would make every class exactly
    # neutral-steering.
    tyre_rear: TyreParams = field(default_factory=lambda: TyreParams(b_y=12.0))

    def __post_init__(self) -> None:
        positive = (
            "mass_kg",
            "yaw_inertia_kgm2",
            "lf_m",
            "lr_m",
            "length_m",
            "width_m",
            "h_cg_m",
            "r_min_m",
            "omega_max",
            "wheel_radius_m",
            "wheel_inertia_kgm2",
            "max_steer_rad",
            "max_steer_rate_radps",
        )
        for name in positive:
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise ValueError(f"{name}: must be a positive finite number, got {value!r}")
        if self.lf_m + self.lr_m >= self.length_m:
            raise ValueError("lf_m + lr_m: the wheelbase must be shorter than length_m")
        if not 0.0 <= self.brake_front_share <= 1.0:
            raise ValueError(f"brake_front_share: must lie in [0, 1], got {self.brake_front_share}")
        if not 0.0 <= self.brake_buildup_s <= 2.0:
            raise ValueError(f"brake_buildup_s: must lie in [0, 2] s, got {self.brake_buildup_s}")

    @property
    def wheelbase_m(self) -> float:
        return self.lf_m + self.lr_m

    @property
    def static_load_front_n(self) -> float:
        return self.mass_kg * G_MPS2 * self.lr_m / self.wheelbase_m

    @property
    def static_load_rear_n(self) -> float:
        return self.mass_kg * G_MPS2 * self.lf_m / self.wheelbase_m

    def cornering_stiffness_n_per_rad(self, mu: float = 1.0) -> tuple[float, float]:
        """Linear cornering stiffness ``C_f, C_r`` per axle at static load.

        The slope of the Magic Formula at zero slip, ``B * C * D`` with
        ``D = mu * F_z``. For the default sedan this is about 160 kN/rad per
        axle at the front, i.e. Rajamani's 80,000 N/rad per tyre [RAJ].
        """
        kf = self.tyre_front.b_y * self.tyre_front.c_y * mu
        kr = self.tyre_rear.b_y * self.tyre_rear.c_y * mu
        return kf * self.static_load_front_n, kr * self.static_load_rear_n

    def understeer_gradient_rad_per_mps2(self, mu: float = 1.0) -> float:
        """``K = m / L * (l_r / C_f - l_f / C_r)`` (Rajamani eq. 3.16 form)."""
        cf, cr = self.cornering_stiffness_n_per_rad(mu)
        return self.mass_kg / self.wheelbase_m * (self.lr_m / cf - self.lf_m / cr)

    def with_changes(self, **changes: object) -> VehicleParams:
        return replace(self, **changes)  # type: ignore[arg-type]


SEDAN = VehicleParams(
    name="sedan",
    mass_kg=1573.0,  # [RAJ]
    yaw_inertia_kgm2=2873.0,  # [RAJ]
    lf_m=1.232,  # paper Table I
    lr_m=1.468,  # paper Table I
    length_m=4.8,  # D-class sedan (e.g. VW Passat B8: 4.77 m) [SPEC]
    width_m=1.6,  # paper Table I (l_w)
    h_cg_m=0.54,  # typical D-class sedan CG height (CarSim D-class: 0.54 m)
    r_min_m=6.12,  # paper Table I
)

SUV = VehicleParams(
    name="suv",
    mass_kg=2278.0,  # [AD14]
    yaw_inertia_kgm2=3210.0,  # [AD14]
    lf_m=1.292,  # [AD14]
    lr_m=1.515,  # [AD14]
    length_m=4.95,  # Cadillac SRX 2010 [SPEC]
    width_m=1.91,  # Cadillac SRX 2010 [SPEC]
    h_cg_m=0.70,  # full-size SUV; NHTSA SSF data put SUV CG at 0.65-0.75 m
    r_min_m=6.1,  # SRX turning circle 12.2 m [SPEC]
)

VAN = VehicleParams(
    name="van",
    mass_kg=1478.9,  # [CRVM]
    yaw_inertia_kgm2=2473.1,  # [CRVM]
    lf_m=1.1508,  # [CRVM]
    lr_m=1.3211,  # [CRVM]
    length_m=4.569,  # [CRVM]
    width_m=1.844,  # [CRVM]
    h_cg_m=0.748,  # [CRVM]
    r_min_m=5.35,  # VW T3 Vanagon turning circle 10.7 m [SPEC]
)

_PICKUP_M, _PICKUP_LF, _PICKUP_LR = 2350.0, 1.62, 2.063  # F-150: 3.683 m wheelbase, ~56 % front
PICKUP = VehicleParams(
    name="pickup",
    mass_kg=_PICKUP_M,  # [SPEC], mid-range kerb mass
    yaw_inertia_kgm2=_PICKUP_M * _PICKUP_LF * _PICKUP_LR,  # [IZ]
    lf_m=_PICKUP_LF,  # [SPEC]
    lr_m=_PICKUP_LR,  # [SPEC]
    length_m=5.89,  # [SPEC]
    width_m=2.03,  # [SPEC]
    h_cg_m=0.80,  # full-size pickup, unladen
    r_min_m=7.3,  # [SPEC]
)

_TRUCK_M, _TRUCK_LF, _TRUCK_LR = 5500.0, 1.85, 2.625  # 4.475 m wheelbase, part-laden
TRUCK = VehicleParams(
    name="truck",
    mass_kg=_TRUCK_M,  # part-laden 7.5 t box truck [SPEC]
    yaw_inertia_kgm2=_TRUCK_M * _TRUCK_LF * _TRUCK_LR,  # [IZ]
    lf_m=_TRUCK_LF,  # [SPEC]
    lr_m=_TRUCK_LR,  # [SPEC]
    length_m=7.5,  # [SPEC]
    width_m=2.2,  # [SPEC]
    h_cg_m=1.10,  # box truck, part-laden
    r_min_m=8.0,  # [SPEC]
    wheel_radius_m=0.40,  # 215/75 R17.5 truck tyre, ~0.40 m loaded radius
    wheel_inertia_kgm2=2 * 8.0,  # truck wheel and tyre, ~8 kg m^2 each
    max_steer_rate_radps=1.0,  # heavier steering; hydraulic truck steering
)

VEHICLE_CLASSES: dict[str, VehicleParams] = {p.name: p for p in (SEDAN, SUV, VAN, PICKUP, TRUCK)}


def vehicle_params(name: str) -> VehicleParams:
    """Parameter set of a vehicle class by name (``sedan``, ``suv``, ...)."""
    try:
        return VEHICLE_CLASSES[name]
    except KeyError:
        allowed = ", ".join(sorted(VEHICLE_CLASSES))
        raise ValueError(f"vehicle: unknown class {name!r}; allowed: {allowed}") from None
