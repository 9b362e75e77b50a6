"""Units, physical constants and the nondimensional scales of the 1D model.

The project has one internal unit system, CGS: cm, g, s, dyn/cm^2 for pressure and
stiffness, mL/s (= cm^3/s) for flow. mmHg and L/min appear only at the edges and are
converted here.

Nomenclature
------------
=============  ==========================================  ==================
symbol         meaning                                      unit
=============  ==========================================  ==================
rho            blood density                                g/cm^3
mu             blood dynamic viscosity (large vessels)      g/(cm s)
K              wall stiffness Eh/r0                         dyn/cm^2
A, A0          lumen area, reference area                   cm^2
Q              volumetric flow                              mL/s
p              transmural pressure                          dyn/cm^2
Y              admittance Q/P                               cm^3/s per dyn/cm^2
omega          angular frequency                            rad/s
=============  ==========================================  ==================

The 1D solver works in the scaled variables of the reference implementation (numerics §1):
length scale ``Lr`` = 1 cm, flow scale ``q_c`` = 10 mL/s, time scale ``Lr^3/q_c`` = 0.1 s
and pressure scale ``rho g Lr``.
"""

from __future__ import annotations

from dataclasses import dataclass

#: dyn/cm^2 per mmHg (the reference implementation's value).
DYN_PER_MMHG: float = 1333.220

#: Cardiac period of the model. [s]  (hard-coded in the reference, numerics Q29)
PERIOD_S: float = 0.85

#: Time steps per cardiac period of the 1D solver.
STEPS_PER_PERIOD: int = 8192

#: Output samples per period written by the solver.
SAMPLES_PER_PERIOD: int = 512


def mmhg_to_dyn(p_mmhg):
    """Convert pressure from mmHg to dyn/cm^2."""
    return p_mmhg * DYN_PER_MMHG


def dyn_to_mmhg(p):
    """Convert pressure from dyn/cm^2 to mmHg."""
    return p / DYN_PER_MMHG


@dataclass(frozen=True, slots=True)
class Blood:
    """Blood properties.

    Parameters
    ----------
    rho : float
        Density. [g/cm^3]
    mu : float
        Dynamic viscosity in the large vessels. [g/(cm s)]
    gamma : float
        Exponent of the power-law axial velocity profile. [-]
    """

    rho: float = 1.055
    mu: float = 0.032
    gamma: float = 9.0

    @property
    def nu(self) -> float:
        """Kinematic viscosity. [cm^2/s]"""
        return self.mu / self.rho


@dataclass(frozen=True, slots=True)
class Scales:
    """Characteristic scales of the nondimensional 1D equations (numerics §1.1-1.2).

    Parameters
    ----------
    length : float
        Characteristic length and radius ``Lr``. [cm]
    flow : float
        Characteristic flow ``q_c``. [mL/s]
    g : float
        Gravitational acceleration, used only as a scaling constant. [cm/s^2]
    blood : Blood
        Blood properties.
    """

    length: float = 1.0
    flow: float = 10.0
    g: float = 981.0
    blood: Blood = Blood()

    @property
    def time(self) -> float:
        """Time scale ``Lr^3/q_c``. [s]"""
        return self.length**3 / self.flow

    @property
    def pressure(self) -> float:
        """Pressure scale ``rho g Lr``. [dyn/cm^2]"""
        return self.blood.rho * self.g * self.length

    @property
    def velocity(self) -> float:
        """Velocity (and wave-speed) scale ``q_c/Lr^2``. [cm/s]"""
        return self.flow / self.length**2

    @property
    def froude2(self) -> float:
        """Squared Froude number ``q_c^2/(g Lr^5)``. [-]"""
        return self.flow**2 / (self.g * self.length**5)

    @property
    def reynolds(self) -> float:
        """Reynolds number ``q_c rho/(mu Lr)``. [-]"""
        return self.flow * self.blood.rho / (self.blood.mu * self.length)

    @property
    def admittance(self) -> float:
        """Admittance scale ``q_c/(rho g Lr)``: Y_phys = Y_nd * this. [cm^3/s per dyn/cm^2]"""
        return self.flow / self.pressure

    def period_nd(self, period_s: float = PERIOD_S) -> float:
        """Nondimensional period for a period in seconds."""
        return period_s / self.time


SCALES = Scales()
