"""Physical parameters of the four-wheel omnidirectional robot.

The symbols are the paper's (Section 2). Wheels 2 and 4 push along the body's
longitudinal axis, wheels 1 and 3 along its lateral axis, and all four turn it
(``docs/errata.md``).

Default values
--------------
The paper gives no numbers, so the defaults describe a realistic indoor four-wheel
omni base of the kind sold for research (a 0.4 m x 0.4 m aluminium chassis, four
100 mm omni wheels at 90 degrees, 24 V DC gear motors):

* ``M = 10 kg``: chassis, battery and four motors.
* ``J = 0.35 kg m^2``: a 10 kg plate 0.4 m x 0.4 m has ``M (a^2 + b^2) / 12 = 0.27``;
  the wheels and motors sit at the rim, which adds about a quarter.
* ``r = 0.05 m``: 100 mm omni wheels; ``d = 0.2 m``: wheel contact to centre.
* ``I = 20``: a 20:1 planetary gearbox (wheel torque = ``I`` x motor torque).
* ``u_max = 0.15 N m`` at the motor shaft: the peak torque of a 40-60 W class DC motor
  (about 3 N m at the wheel, 60 N of traction per wheel).
* Viscous friction ``Bv = 1.5 N s/m``, ``Bvn = 1.8 N s/m`` (the lateral axis rolls on a
  different roller set, so it is taken slightly lossier); ``Bw = 0.2 N m s/rad``
  (about ``4 d^2 Bv / 1.2``, the same losses seen at the wheel radius ``d``).
* Coulomb friction ``Cv = 2.0 N``, ``Cvn = 2.4 N``: a rolling-resistance coefficient of
  about 0.02 times the weight (98 N); ``Cw = 0.4 N m``, the same forces at ``d``.

:data:`PRESETS` adds a light (2.5 kg, 10:1 gearbox) and a heavy (25 kg) robot, used to
check that the default tuning adapts to the robot.
"""

from __future__ import annotations

import dataclasses
import sys
from dataclasses import dataclass, fields
from pathlib import Path

from omnihinf._suggest import nearest
from omnihinf._validation import as_positive
from omnihinf.errors import ConfigError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on Python 3.10 only
    import tomli as tomllib  # type: ignore[import-not-found,unused-ignore]  # 3.10 only


@dataclass(frozen=True)
class RobotParams:
    """Frozen, validated physical parameters (SI units).

    Attributes
    ----------
    M : float
        Vehicle mass, kg.
    J : float
        Yaw moment of inertia about the centre of gravity, kg m^2.
    r : float
        Wheel radius, m.
    d : float
        Distance of each wheel's contact point from the centre of gravity, m.
    I : float
        Transmission ratio, wheel torque / motor torque (dimensionless, > 0).
    Bv : float
        Viscous friction along the body's longitudinal axis, N s/m.
    Bvn : float
        Viscous friction along the body's lateral axis, N s/m.
    Bw : float
        Viscous friction of the yaw motion, N m s/rad.
    Cv : float
        Coulomb friction along the longitudinal axis, N.
    Cvn : float
        Coulomb friction along the lateral axis, N.
    Cw : float
        Coulomb friction of the yaw motion, N m.
    u_max : float
        Motor torque limit (each motor, at the motor shaft), N m.
    """

    M: float = 10.0
    J: float = 0.35
    r: float = 0.05
    d: float = 0.2
    I: float = 20.0  # noqa: E741 - the paper's symbol
    Bv: float = 1.5
    Bvn: float = 1.8
    Bw: float = 0.2
    Cv: float = 2.0
    Cvn: float = 2.4
    Cw: float = 0.4
    u_max: float = 0.15

    #: fields that must be strictly positive; the friction terms may be zero.
    _STRICT = ("M", "J", "r", "d", "I", "u_max")

    def __post_init__(self) -> None:
        for f in fields(self):
            strict = f.name in self._STRICT
            v = as_positive(getattr(self, f.name), f"params.{f.name}", allow_zero=not strict)
            object.__setattr__(self, f.name, v)

    # ------------------------------------------------------------------ helpers
    @property
    def wheel_gain(self) -> float:
        """Traction force per unit motor torque, ``I / r`` (1/m)."""
        return self.I / self.r

    def replace(self, **changes: float) -> RobotParams:
        """Return a copy with some fields changed (validated again)."""
        _check_keys(changes, "replace()")
        return dataclasses.replace(self, **changes)

    def scaled(self, **factors: float) -> RobotParams:
        """Return a copy with fields multiplied by factors, e.g. ``scaled(Bw=1.6)``."""
        _check_keys(factors, "scaled()")
        return self.replace(**{k: getattr(self, k) * float(v) for k, v in factors.items()})

    def as_dict(self) -> dict[str, float]:
        """Field name -> value."""
        return {f.name: getattr(self, f.name) for f in fields(self)}

    @classmethod
    def from_mapping(cls, data: dict, source: str = "mapping") -> RobotParams:
        """Build from a mapping with the paper's key names; missing keys keep defaults."""
        _check_keys(data, source)
        return cls(**{k: data[k] for k in data})

    @classmethod
    def from_toml(cls, path: str | Path) -> RobotParams:
        """Load from a TOML file with exactly the paper's key names.

        Keys may sit at the top level or in a ``[robot]`` table. Missing keys keep the
        defaults; unknown keys are an error that names the nearest valid key. A
        ``[controller]`` table (``Q``, ``r``, ``rho``) is ignored here and read by
        :func:`omnihinf.control.tuning.controller_table`.
        """
        path = Path(path)
        data = read_toml(path)
        # a [controller] table holds Q, r, rho (omnihinf.control.tuning.controller_table)
        data = {k: v for k, v in data.items() if k != "controller"}
        if "robot" in data and isinstance(data["robot"], dict):
            data = data["robot"]
        for k, v in data.items():
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise ConfigError(f"{path}: key {k!r} must be a number, got {v!r}")
        return cls.from_mapping(data, source=str(path))


def read_toml(path: str | Path) -> dict:
    """Parse a ``--params`` TOML file; a missing or malformed file is a ConfigError."""
    path = Path(path)
    try:
        with path.open("rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise ConfigError(f"params: file not found: {path}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"params: {path} is not valid TOML ({exc})") from None


#: Words a user writes for each parameter (``nearest`` tries them before spelling).
MEANINGS: dict[str, str] = {
    **dict.fromkeys(("mass", "weight", "vehicle mass", "robot mass"), "M"),
    **dict.fromkeys(
        ("inertia", "moment of inertia", "yaw inertia", "rotational inertia", "izz"), "J"
    ),
    **dict.fromkeys(("wheel radius", "radius", "wheel r", "wheel diameter", "diameter"), "r"),
    **dict.fromkeys(
        ("wheel distance", "distance", "lever", "arm", "base radius", "wheelbase", "track"), "d"
    ),
    **dict.fromkeys(
        ("gear", "gear ratio", "gearing", "ratio", "transmission", "reduction", "gearbox"), "I"
    ),
    **dict.fromkeys(
        ("torque limit", "max torque", "torque max", "umax", "max u", "motor torque"), "u_max"
    ),
    **dict.fromkeys(("viscous", "viscous friction", "damping"), "Bv"),
    **dict.fromkeys(("coulomb", "coulomb friction", "friction"), "Cv"),
}


def _check_keys(data: dict, source: str) -> None:
    valid = [f.name for f in fields(RobotParams)]
    for k in data:
        if k not in valid:
            # the quantity's name first (mass -> M), then spelling (Bnv -> Bvn)
            near = nearest(str(k), valid, MEANINGS)
            hint = f"; did you mean {near!r}?" if near else ""
            raise ConfigError(
                f"{source}: unknown parameter {k!r}{hint} (valid keys: {', '.join(valid)})"
            )


#: Named robots: the default base, a light one and a heavy one.
PRESETS: dict[str, RobotParams] = {
    "default": RobotParams(),
    # 2.5 kg educational base, 60 mm wheels, 10:1 gearbox, small motors.
    "light": RobotParams(
        M=2.5,
        J=0.03,
        r=0.03,
        d=0.12,
        I=10.0,
        Bv=0.4,
        Bvn=0.5,
        Bw=0.02,
        Cv=0.5,
        Cvn=0.6,
        Cw=0.06,
        u_max=0.08,
    ),
    # 25 kg service base, 150 mm wheels, 30:1 gearbox.
    "heavy": RobotParams(
        M=25.0,
        J=1.6,
        r=0.075,
        d=0.3,
        I=30.0,
        Bv=4.0,
        Bvn=4.5,
        Bw=0.8,
        Cv=5.0,
        Cvn=6.0,
        Cw=1.5,
        u_max=0.3,
    ),
}


# --------------------------------------------------------------------- plausibility
#: Typical ranges of a wheeled indoor/outdoor mobile robot (SI units): far outside them a
#: value is almost always in another unit. ``(low, high, unit)``.
TYPICAL: dict[str, tuple[float, float, str]] = {
    "M": (0.3, 500.0, "kg"),
    "r": (0.01, 0.5, "m"),
    "d": (0.03, 2.0, "m"),
    "I": (1.0, 300.0, ""),
    "u_max": (1e-3, 50.0, "N m"),
}
#: Range of ``J / (M d^2)``: a plate whose wheels sit at ``d`` gives 0.3-1 (default 0.875).
INERTIA_RATIO = (0.05, 5.0)
#: Other units a value may have been written in: (name, factor to SI) per parameter.
_OTHER_UNITS: dict[str, tuple[tuple[str, float], ...]] = {
    "M": (("grams", 1e-3), ("pounds", 0.4536)),
    "r": (("millimetres", 1e-3), ("centimetres", 1e-2), ("a diameter", 0.5)),
    "d": (("millimetres", 1e-3), ("centimetres", 1e-2)),
    "u_max": (("mN m", 1e-3), ("N cm", 1e-2)),
}


def _unit_guess(name: str, value: float) -> str:
    """``" (grams? use M = 14)"`` when ``value`` in another unit lands in the typical range."""
    lo, hi, unit = TYPICAL[name]
    if name == "I" and 0 < value < 1 and lo <= 1 / value <= hi:
        return f"; written motor : wheel? (I is wheel torque / motor torque: I = {1 / value:.4g})"
    for what, f in _OTHER_UNITS.get(name, ()):
        if lo <= value * f <= hi:
            return f"; {what}? (use {name} = {value * f:.4g} {unit})".replace(" )", ")")
    return ""


def plausibility(p: RobotParams) -> list[str]:
    """What looks wrong with a robot's parameters, most likely mistake first.

    Checks each of ``M``, ``r``, ``d``, ``I``, ``u_max`` against :data:`TYPICAL` (naming
    the unit it was likely written in: ``M = 14000`` reads as grams), the wheel inside
    the base (``r < d``), and the inertia against mass and size, ``0.05 <= J / (M d^2) <=
    5`` (:data:`INERTIA_RATIO`; a plate of the robot's size gives about 0.3-1, so far off
    ``J`` is in g m^2 or kg cm^2, or ``M`` or ``d`` in another unit). An empty list: the
    robot looks plausible. Messages name the field (``params.M``) and the fix.
    """
    issues: list[str] = []
    for name, (lo, hi, unit) in TYPICAL.items():
        v = getattr(p, name)
        if not lo <= v <= hi:
            side = "above" if v > hi else "below"
            issues.append(
                f"params.{name} = {v:.6g} {unit} is {side} the typical {lo:g}-{hi:g} {unit} of a "
                f"mobile robot{_unit_guess(name, v)}".replace("  ", " ")
            )
    if p.r >= p.d:
        issues.append(
            f"params.r = {p.r:.6g} m (wheel radius) is not smaller than params.d = {p.d:.6g} m "
            "(wheel contact to centre); r and d swapped, or a diameter?"
        )
    ratio = p.J / (p.M * p.d**2)
    lo, hi = INERTIA_RATIO
    if not issues and not lo <= ratio <= hi:
        hint = "J in g m^2 or kg cm^2?" if ratio > hi else "J in another unit, or M or d too large?"
        issues.append(
            f"params.J = {p.J:.6g} kg m^2 does not fit M = {p.M:.6g} kg and d = {p.d:.6g} m "
            f"(J / (M d^2) = {ratio:.3g}, a robot has {lo:g}-{hi:g}); {hint} "
            f"(a plate of this size: J about {0.8 * p.M * p.d**2:.3g} kg m^2)"
        )
    return issues
