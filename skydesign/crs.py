"""The local ground frame: input coordinates <-> metres on the ground, with a bound on its error.

Every distance a check uses is measured in one plane, the *local frame* of the network:

- longitude/latitude, and every projected CRS (Web Mercator, UTM, state plane in feet, ...), are
  taken through the CRS's own geodetic datum to a transverse Mercator centred on the data (the
  midpoint of its longitude range, wrapped across ±180°, and of its latitude range). A projected
  CRS's own scale distortion (2.0 for Web Mercator at 60° N, 0.9996 to 1.0010 for UTM) is thereby
  removed: the file's x/y are positions, never lengths.
- The frame is conformal (angles at a point are the ground's) and its scale factor grows away
  from its central meridian as ``k(x) = k0 cosh(x / R)`` at most, ``R = b²/a`` of the ellipsoid
  (``sqrt(ρν) >= b > b²/a`` everywhere). ``k0 = 1 / cosh(x_edge / R)``, with ``x_edge`` the
  farthest node from the central meridian plus `FRAME_BUFFER_M`, so that ``k0 <= k <= 1``
  over the network: a distance in the frame is never longer than on the ground, and shorter by at
  most ``scale_error · d``, ``scale_error = 1 - k0``. Shorter distances are on the safe side: a
  clearance found in the frame is one the ground has. The one place where the frame errs the other
  way is a disk cut out of an airway (the intersection's), drawn with its ground radius where the
  ground disk's image is ``k`` times smaller: a check can miss a strip of width at most
  ``scale_error · r_IT``. Rule X adds that to ``r_a`` (`LocalFrame.slack_m`), and `check_margin`
  refuses a network where it could exceed the sizing margin for any radius a design can have
  (``r_IT`` is shorter than the longest airway, or C1 fails).
- A file without a CRS is metres in a local frame already; large values (UTM-sized) are
  re-centred on a rounded origin so that differences keep sub-micrometre resolution. An
  engineering (local) CRS is the same, in its unit.

Heights (``z``) are metres for longitude/latitude and the CRS's unit otherwise (feet in a feet
CRS). Radii, widths and heights are always ground metres, whatever the CRS.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from pyproj import CRS, Transformer
from pyproj.enums import TransformDirection
from pyproj.exceptions import CRSError

from skydesign.errors import InputError

#: The frame's scale is bounded (``k <= 1``) this far beyond the nodes' extent, metres, so that
#: volumes round the outermost nodes are covered too.
FRAME_BUFFER_M = 1000.0
#: No network spans more than the Earth's circumference: a node farther than this from the
#: network's centre (metres) is a unit or CRS mistake, refused before any length is computed.
MAX_EXTENT_M = 4.0e7
#: Projecting a node to the frame and back must return it to within this (metres), else the
#: coordinates lie outside the domain where the CRS can be inverted.
ROUND_TRIP_TOL_M = 1e-4
#: Coordinates in a local frame (no CRS) larger than this (metres) are re-centred on an origin
#: rounded to `ORIGIN_ROUNDING_M`.
RECENTRE_ABOVE_M = 1e5
ORIGIN_ROUNDING_M = 1000.0
#: x/y that fit longitude/latitude ranges, span under this many units and lie farther than it
#: from (0, 0) look like degrees (see `looks_like_lonlat`).
LONLAT_LOOK_SPAN = 2.0
#: CRS text longer than this is cut in messages.
MAX_CRS_TEXT = 80


@dataclass(frozen=True, eq=False)
class LocalFrame:
    """The plane every check measures in, and the way to and from the input's coordinates.

    Attributes
    ----------
    crs : the input CRS as given (None: metres in a local frame).
    unit_m : metres per input unit of a linear frame (no CRS, engineering CRS).
    z_unit_m : metres per unit of the input's ``z``.
    origin_m : (x, y) subtracted from a linear frame's metric coordinates.
    tm : the local transverse Mercator as a PROJ string (scale 1; ``k0`` applied on top), or None
        for a linear frame.
    k0 : scale factor on the central meridian.
    scale_error : ``1 - k0``: a distance in the frame is short of the ground distance by at most
        this fraction of it (never longer).
    span_m : the diagonal of the nodes' extent in the frame, metres.
    """

    crs: str | None = None
    unit_m: float = 1.0
    z_unit_m: float = 1.0
    origin_m: tuple = (0.0, 0.0)
    tm: str | None = None
    k0: float = 1.0
    scale_error: float = 0.0
    span_m: float = 0.0
    _source: CRS | None = None

    @property
    def error_m(self) -> float:
        """Largest amount by which a distance in the frame is short of the ground distance."""
        return self.scale_error * self.span_m

    def slack_m(self, radius_m: float) -> float:
        """Width of the strip a disk of ground radius ``radius_m``, drawn in the frame, may cover
        beyond the ground disk's image: ``scale_error · radius_m`` (0 in a linear frame)."""
        return self.scale_error * float(radius_m)

    @property
    def _datum(self) -> CRS:
        """Longitude/latitude on the input CRS's own datum (of a frame with ``tm``)."""
        # local_frame makes a frame with tm only from a CRS whose geodetic CRS it has checked
        assert self._source is not None and self._source.geodetic_crs is not None
        return self._source.geodetic_crs

    @cached_property
    def _to_lonlat(self) -> Transformer:
        """The input CRS -> longitude/latitude on its own datum (no datum shift)."""
        return Transformer.from_crs(self._source, self._datum, always_xy=True)

    @cached_property
    def _tm(self) -> Transformer:
        assert self.tm is not None  # asked for only after the linear frame (tm None) has returned
        return Transformer.from_pipeline(self.tm)

    def to_m(self, xy) -> np.ndarray:
        """Input x/y (n, 2) -> frame metres (n, 2)."""
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        if self.tm is None:
            return xy * self.unit_m - np.asarray(self.origin_m)
        with np.errstate(all="ignore"):
            lon, lat = self._to_lonlat.transform(xy[:, 0], xy[:, 1])
            x, y = self._tm.transform(lon, lat)
        return np.column_stack([x, y]) * self.k0

    def from_m(self, xy_m) -> np.ndarray:
        """Frame metres (..., 2) -> input x/y."""
        xy_m = np.asarray(xy_m, dtype=float)
        if self.tm is None:
            return (xy_m + np.asarray(self.origin_m)) / self.unit_m
        lon, lat = self._lonlat(xy_m)
        x, y = self._to_lonlat.transform(lon, lat, direction=TransformDirection.INVERSE)
        return np.stack([x, y], axis=-1)

    def to_crs(self, xy_m, target: CRS) -> np.ndarray:
        """Frame metres (..., 2) -> coordinates in ``target`` (vectorised)."""
        xy_m = np.asarray(xy_m, dtype=float)
        if self.tm is None:
            xy = self.from_m(xy_m)
            if self._source is None or self._source == target:
                return xy
            x, y = Transformer.from_crs(self._source, target, always_xy=True).transform(xy[..., 0], xy[..., 1])
        elif self._source == target:
            return self.from_m(xy_m)
        else:
            lon, lat = self._lonlat(xy_m)
            x, y = Transformer.from_crs(self._datum, target, always_xy=True).transform(lon, lat)
        return np.stack([x, y], axis=-1)

    def from_crs(self, xy, source) -> np.ndarray:
        """Coordinates (n, 2) in the CRS ``source`` (e.g. WGS 84 lon/lat) -> frame metres."""
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        source = CRS.from_user_input(source)
        if self.tm is None:
            if self._source is not None and source != self._source:
                xy = np.column_stack(Transformer.from_crs(source, self._source, always_xy=True).transform(xy[:, 0], xy[:, 1]))
            return self.to_m(xy)
        lon, lat = Transformer.from_crs(source, self._datum, always_xy=True).transform(xy[:, 0], xy[:, 1])
        x, y = self._tm.transform(lon, lat)
        return np.column_stack([x, y]) * self.k0

    def _lonlat(self, xy_m: np.ndarray) -> tuple:
        return self._tm.transform(xy_m[..., 0] / self.k0, xy_m[..., 1] / self.k0, direction=TransformDirection.INVERSE)


def _short(text, limit: int = MAX_CRS_TEXT) -> str:
    text = repr(text)
    return text if len(text) <= limit else text[: limit - 5] + "...'"


def resolve_crs(crs_text) -> CRS:
    """The pyproj CRS of ``crs_text``; `InputError` if it is unknown or not of map coordinates."""
    try:
        crs = CRS.from_user_input(crs_text)
    except (CRSError, TypeError, ValueError):
        raise InputError(f"CRS {_short(crs_text)} is not a CRS pyproj knows: give an EPSG code (e.g. EPSG:4326) or a PROJ string") from None
    if crs.is_compound:
        crs = crs.sub_crs_list[0]
    if crs.is_geocentric or crs.is_vertical:
        kind = "geocentric (Earth-centred x, y, z)" if crs.is_geocentric else "vertical (heights only)"
        raise InputError(f"CRS {_short(crs_text)} is {kind}, not a CRS of map coordinates: give the projected or "
                         "longitude/latitude CRS of x and y (e.g. a UTM zone, or EPSG:4326)")
    return crs


def looks_like_lonlat(xy) -> bool:
    """True when x/y read as metres look like longitude/latitude instead (for a warning).

    The one rule: every finite point fits the longitude/latitude ranges, the points span less
    than `LONLAT_LOOK_SPAN` units on both axes, and lie farther than that from (0, 0) on one of
    them (a few hundred metres of a city in degrees; never a real network in metres).
    """
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    finite = xy[np.isfinite(xy).all(axis=1)]
    if not len(finite):
        return False
    if not (np.all(np.abs(finite[:, 0]) <= 180) and np.all(np.abs(finite[:, 1]) <= 90)):
        return False
    span = finite.max(axis=0) - finite.min(axis=0)
    return bool(np.all(span < LONLAT_LOOK_SPAN) and np.any(np.abs(finite.mean(axis=0)) > LONLAT_LOOK_SPAN))


def coordinate_names(node_attrs) -> tuple[str, str]:
    """Which node attributes hold the positions: ``("x", "y")``, or ``("lon", "lat")`` when no
    node has ``x`` or ``y`` and some have ``lon``/``lat`` (then the CRS is EPSG:4326 unless given)."""
    attrs = list(node_attrs)
    if not any(d.get("x") is not None or d.get("y") is not None for d in attrs) and any(d.get("lon") is not None for d in attrs):
        return "lon", "lat"
    return "x", "y"


def input_crs(source: str, crs, file_crs, xy, lonlat: bool) -> tuple[str | None, list[str]]:
    """The CRS of a file's node coordinates, and the warnings about it.

    ``crs`` (the caller's) wins over ``file_crs`` (the graph's ``crs`` attribute); with neither,
    ``lon``/``lat`` nodes (``lonlat``) are EPSG:4326 and anything else is metres in a local frame,
    with a warning when ``xy`` looks like longitude/latitude (`looks_like_lonlat`).
    """
    warnings = []
    if crs is not None and file_crs is not None and str(crs).lower() != str(file_crs).lower():
        warnings.append(f"{source}: --crs {crs} overrides the file's crs {file_crs}")
    crs_text = crs if crs is not None else file_crs
    if crs_text is None and lonlat:
        crs_text = "EPSG:4326"
        warnings.append(f"{source}: nodes carry lon/lat and no crs: read as EPSG:4326")
    if crs_text is None and looks_like_lonlat(xy):
        warnings.append(
            f"{source}: the file has no crs, so x and y are read as metres, but they look like "
            "longitude/latitude; if they are, pass --crs EPSG:4326"
        )
    return crs_text, warnings


def local_frame(crs_text, xy, lonlat: bool = False) -> LocalFrame:
    """The local ground frame of nodes at input coordinates ``xy`` (n, 2) in the CRS ``crs_text``
    (an EPSG code, PROJ string or pyproj CRS; None: metres in a local frame). ``lonlat``: the
    positions came from ``lon``/``lat`` attributes, so the CRS must be geographic.

    Raises `InputError` when the CRS is unknown or not of map coordinates, when the coordinates do
    not fit a geographic CRS, cannot be transformed (outside the CRS's domain), or lie farther
    apart than `MAX_EXTENT_M`.
    """
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    finite = xy[np.isfinite(xy).all(axis=1)]
    crs = None if crs_text is None else resolve_crs(crs_text)
    if lonlat and not (crs is not None and crs.is_geographic):
        raise InputError(f"the nodes carry lon/lat (no x, y) but the CRS {_short(crs_text)} is not longitude/latitude: "
                         "give x and y in that CRS, or drop the crs")
    if crs is None or not (crs.is_geographic or crs.is_projected):
        return _linear_frame(crs, finite, crs_text)
    text = str(crs_text)
    ell = crs.ellipsoid
    if crs.geodetic_crs is None or ell is None:
        raise InputError(f"the CRS {_short(text)} has no geodetic datum, so its x/y cannot be placed on the ground: "
                         "give a CRS with one (an EPSG code), or no crs for metres in a local frame")
    if crs.is_geographic:
        if len(finite) and not (np.all(np.abs(finite[:, 1]) <= 90) and np.all(np.abs(finite[:, 0]) <= 360)):
            raise InputError(f"coordinates are outside longitude/latitude ranges but the CRS {_short(text)} is geographic: check the crs attribute or --crs")
        lonlat_deg = finite
    else:
        with np.errstate(all="ignore"):
            lonlat_deg = np.column_stack(Transformer.from_crs(crs, crs.geodetic_crs, always_xy=True).transform(finite[:, 0], finite[:, 1]))
        _refuse_untransformable(finite, lonlat_deg, text)
    lon0, lat0 = _centre(lonlat_deg)
    tm = (f"+proj=pipeline +step +proj=unitconvert +xy_in=deg +xy_out=rad +step +proj=tmerc +lat_0={lat0!r} +lon_0={lon0!r} "
          f"+k=1 +x_0=0 +y_0=0 +a={ell.semi_major_metre!r} +b={ell.semi_minor_metre!r}")
    with np.errstate(all="ignore"):
        x, y = Transformer.from_pipeline(tm).transform(lonlat_deg[:, 0], lonlat_deg[:, 1])
    xy_tm = np.column_stack([x, y])
    _refuse_untransformable(finite, xy_tm, text)
    _refuse_far(xy_tm)
    radius_m = ell.semi_minor_metre**2 / ell.semi_major_metre
    x_edge = (float(np.abs(xy_tm[:, 0]).max()) if len(xy_tm) else 0.0) + FRAME_BUFFER_M
    k0 = 1.0 / math.cosh(x_edge / radius_m)
    frame = LocalFrame(crs=text, z_unit_m=1.0 if crs.is_geographic else _unit_m(crs), tm=tm, k0=k0,
                       scale_error=1.0 - k0, span_m=_span(xy_tm * k0), _source=crs)
    if not crs.is_geographic and len(finite):
        back = frame.from_m(xy_tm * k0)
        miss_m = float(np.max(np.abs(back - finite))) * _unit_m(crs)
        if not miss_m <= ROUND_TRIP_TOL_M:
            raise InputError(f"the coordinates are outside the domain of the CRS {_short(text)}: projecting them to the "
                             f"ground and back moves a node by {miss_m:.3g} m; check the crs attribute or --crs")
    return frame


def _linear_frame(crs: CRS | None, finite: np.ndarray, crs_text) -> LocalFrame:
    unit_m = 1.0 if crs is None else _unit_m(crs)
    origin = np.zeros(2)
    with np.errstate(all="ignore"):
        metric = finite * unit_m
        if len(metric) and np.abs(metric).max() > RECENTRE_ABOVE_M:
            mid = metric.min(axis=0) / 2 + metric.max(axis=0) / 2  # halves first: no overflow
            origin = np.where(np.isfinite(mid), np.round(mid / ORIGIN_ROUNDING_M) * ORIGIN_ROUNDING_M, 0.0)
        _refuse_far(metric - origin)
    return LocalFrame(crs=None if crs_text is None else str(crs_text), unit_m=unit_m, z_unit_m=unit_m, _source=crs, origin_m=(float(origin[0]), float(origin[1])),
                      span_m=_span(metric - origin))


def _unit_m(crs: CRS) -> float:
    try:
        return float(crs.axis_info[0].unit_conversion_factor or 1.0)
    except (IndexError, AttributeError):
        return 1.0


def _centre(lonlat: np.ndarray) -> tuple[float, float]:
    """Midpoint of the longitude range (wrapped across ±180°) and of the latitude range."""
    if not len(lonlat):
        return 0.0, 0.0
    rad = np.radians(lonlat[:, 0])
    s, c = np.sin(rad).mean(), np.cos(rad).mean()
    ref = math.degrees(math.atan2(s, c)) if math.hypot(s, c) > 1e-9 else float(lonlat[0, 0])
    rel = (lonlat[:, 0] - ref + 180.0) % 360.0 - 180.0
    lon0 = (ref + (rel.min() + rel.max()) / 2 + 180.0) % 360.0 - 180.0
    return float(lon0), float((lonlat[:, 1].min() + lonlat[:, 1].max()) / 2)


def _span(xy_m: np.ndarray) -> float:
    if not len(xy_m):
        return 0.0
    return float(np.hypot(*(xy_m.max(axis=0) - xy_m.min(axis=0))))


def _refuse_untransformable(xy_in: np.ndarray, out: np.ndarray, crs_text: str) -> None:
    bad = ~np.isfinite(out).all(axis=1)
    if bad.any():
        x, y = xy_in[np.flatnonzero(bad)[0]]
        raise InputError(f"{int(bad.sum())} node(s), e.g. at x = {x!r}, y = {y!r}, cannot be placed on the ground from the CRS "
                         f"{_short(crs_text)} (outside the area the CRS covers): check the coordinates and the crs attribute or --crs")


def _refuse_far(xy_m: np.ndarray) -> None:
    """No coordinate (metres, re-centred) may exceed `MAX_EXTENT_M`: lengths and directions stay finite."""
    with np.errstate(all="ignore"):
        far = ~(np.abs(xy_m) <= MAX_EXTENT_M).all(axis=1)
    if far.any():
        x, y = xy_m[np.flatnonzero(far)[0]]
        raise InputError(f"{int(far.sum())} node(s) lie more than {MAX_EXTENT_M:.0e} m (the Earth's circumference) from the "
                         f"network's centre (e.g. at {x:.3g}, {y:.3g} m): no network is that large; check the coordinates, their unit and the crs")


def refuse_far_heights(z_m: np.ndarray) -> None:
    """Heights (metres) beyond `MAX_EXTENT_M` are refused like positions."""
    with np.errstate(all="ignore"):
        far = ~(np.abs(z_m) <= MAX_EXTENT_M)
    if far.any():
        raise InputError(f"{int(far.sum())} node(s) have |z| above {MAX_EXTENT_M:.0e} m (e.g. z = {z_m[np.flatnonzero(far)[0]]:.3g} m): "
                         "no airway flies there; check the z values and their unit")


def check_margin(frame: LocalFrame, margin_m: float, longest_m: float) -> None:
    """Refuse a network whose frame could err past what the sizing margin absorbs.

    Distances in the frame are never longer than on the ground. A disk cut out of an airway may
    cover a strip of width up to ``frame.slack_m(r_IT)`` beyond its ground image, and any design
    that passes C1 has ``r_IT`` shorter than the longest airway ``longest_m``: a design sized with
    ``x >= b + margin`` keeps ``x > b`` on the ground when ``frame.slack_m(longest_m) <= margin``.
    """
    slack_m = frame.slack_m(longest_m)
    if slack_m > margin_m:
        raise InputError(
            f"the network spans {frame.span_m / 1000:.3g} km; over that extent the local frame's scale error "
            f"({frame.scale_error:.2g}) on an intersection as large as the longest airway ({longest_m:.4g} m) reaches "
            f"{slack_m:.2g} m, more than the margin {margin_m:g} m: split the network or raise --margin (to at least {slack_m:.2g})"
        )
