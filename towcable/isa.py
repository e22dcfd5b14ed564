"""ISA troposphere (ICAO Doc 7488): density with geometric altitude, for numbers, numpy arrays and
CasADi symbols alike (plain arithmetic only, so derivatives are exact when it is symbolic).

    rho(h) = rho0 * (1 - L h / T0) ** (g / (R L) - 1),   L = 0.0065 K/m, R = 287.05287 J/(kg K)

Valid to 11 km; altitudes below -500 m or above 11 km are the caller's error.  The ``vacuum``
atmosphere of the params (verification runs) is density 0 everywhere.
"""
from __future__ import annotations

from .constants import G0   # standard gravity [m/s^2]
LAPSE_K_PER_M = 0.0065
R_AIR = 287.05287     # specific gas constant of dry air [J/(kg K)]
EXPONENT = G0 / (R_AIR * LAPSE_K_PER_M) - 1.0   # 4.2559


def density(alt_msl_m, rho0=1.225, t0=288.15):
    """Air density [kg/m^3] at geometric altitude ``alt_msl_m`` above mean sea level."""
    return rho0 * (1.0 - LAPSE_K_PER_M * alt_msl_m / t0) ** EXPONENT


def density_fn(atmosphere):
    """A density function of local height z [m] for a :class:`towcable.params.Atmosphere`."""
    if atmosphere.model == "vacuum":
        return lambda z: 0.0 * z
    rho0, t0, z0 = atmosphere.sea_level_density_kgpm3, atmosphere.sea_level_temperature_K, atmosphere.ground_altitude_m
    return lambda z: density(z0 + z, rho0, t0)
