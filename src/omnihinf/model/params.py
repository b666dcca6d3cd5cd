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


def _check_keys(data: dict, source: str) -> None:
    valid = [f.name for f in fields(RobotParams)]
    for k in data:
        if k not in valid:
            near = nearest(str(k), valid)  # transpositions first: Bnv -> Bvn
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
