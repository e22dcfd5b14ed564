"""The frame convention of the whole project — stated here, once.

The paper (Sgarioto, Williams & Trivailo 2006) writes positions as (x, y, z) with x, y horizontal
and z **up**.  We fix its horizontal axes to the ground:

    paper x = North,   paper y = East,   paper z = Up = -Down     (MAVLink LOCAL_NED: x N, y E, z D)

so heading chi (eqs 7-8) is measured from North towards East, exactly like a compass heading and
MAVLink's yaw, and a positive velocity roll mu (eq. 15) banks right and turns towards East.
Note that (N, E, Up) is a left-handed triple: nothing in this project takes a cross product in the
paper frame; vector algebra that needs handedness is done in NED.

The local origin (x = y = 0, z = 0 at ``atmosphere.ground_altitude_m`` above MSL) sits at
``sim.home_lat_deg, sim.home_lon_deg``.  Terrain grids (ESRI ASCII) use easting for their x and
northing for their y, so a grid's columns run along paper y and its rows along paper x.
"""
from __future__ import annotations

import math

import numpy as np

EARTH_RADIUS_M = 6378137.0  # WGS-84 equatorial radius; a flat-earth tangent plane is enough for km ranges


def paper_to_ned(v):
    """(x N, y E, z up) -> (N, E, D); works on the last axis of arrays."""
    v = np.asarray(v, dtype=float)
    out = v.copy()
    out[..., 2] = -v[..., 2]
    return out


ned_to_paper = paper_to_ned  # the map is its own inverse


def ned_to_geodetic(n_m, e_m, d_m, lat0_deg, lon0_deg, alt0_m):
    """Local tangent-plane NED offsets -> (lat deg, lon deg, alt m MSL), flat-earth approximation."""
    lat = lat0_deg + math.degrees(n_m / EARTH_RADIUS_M)
    lon = lon0_deg + math.degrees(e_m / (EARTH_RADIUS_M * math.cos(math.radians(lat0_deg))))
    return lat, lon, alt0_m - d_m


def geodetic_to_ned(lat_deg, lon_deg, alt_m, lat0_deg, lon0_deg, alt0_m):
    """Inverse of :func:`ned_to_geodetic`."""
    n = math.radians(lat_deg - lat0_deg) * EARTH_RADIUS_M
    e = math.radians(lon_deg - lon0_deg) * EARTH_RADIUS_M * math.cos(math.radians(lat0_deg))
    return n, e, alt0_m - alt_m
