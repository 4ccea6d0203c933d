"""One field's maps from its work samples: the pipeline every export uses.

samples (antenna positions, draught, depth, speed, faults, fix quality)
  -> UTM metres (the field's zone) -> heading from the track -> tine positions
  -> cleaning (:mod:`processing.maps.cleaning`)
  -> the field's depth exponent (:mod:`processing.maps.resistance`) -> the index
  -> trimming at +-3 SD -> cells at the tine with confidence (:mod:`processing.maps.cells`)
  -> surfaces on a 2 m grid (:mod:`processing.maps.surface`): soil resistance, depth,
     relative elevation (the field's plane plus the kriged micro-relief), micro-relief, roughness
  -> management zones (:mod:`processing.maps.zones`)

Everything an export must name (the cleaning, the exponent, each surface's
method and variogram, the zones) is in :meth:`FieldMaps.provenance`.
"""

from __future__ import annotations

import dataclasses
import math
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

import numpy as np
from threadpoolctl import threadpool_limits

from processing._num import FloatArray
from processing.errors import TlogError
from processing.maps.cells import CellInputs, ConfidenceRules, make_cells, segments
from processing.maps.cleaning import CODE, CleaningReport, CleaningRules, clean, report, trim
from processing.maps.depth import Compliance, fit_compliance, index_depth
from processing.maps.lever import heading_from_track, tine_position, yaw_rate_deg_s
from processing.maps.projection import to_utm, utm_epsg
from processing.maps.resistance import (
    FIT_RULES,
    ExponentFit,
    FitRules,
    SpeedTerm,
    fit_depth_exponent,
    resistance_index_kn,
)
from processing.maps.surface import (
    Grid,
    KrigeParams,
    Surface,
    VariogramRules,
    grid_for,
    interpolate,
    worked_mask,
)
from processing.maps.undulation import Plane, detrended, fit_plane, ground_elevation_m, ground_point
from processing.maps.zones import Zones, zones

#: surface name -> (cell column, unit, placed at)
SURFACES = {
    "soil_resistance": ("resistance_kn", "kN", "tine"),
    "depth": ("depth_mm", "mm", "tine"),
    "relative_elevation": ("elevation_m", "m", "tractor"),
    "micro_relief": ("micro_relief_mm", "mm", "tractor"),
    "roughness": ("roughness_mm", "mm", "tractor"),
}


class MapInputError(TlogError, ValueError):
    """Samples that cannot make a map (none in work, no position); says why."""


@dataclass
class WorkSamples:
    """A field's samples in time order (the controller's derived state with GNSS interpolated to it).

    Positions are the GNSS antenna's; ``pass_id`` < 0 is outside any pass."""

    t_ns: np.ndarray
    pass_id: np.ndarray
    lat_deg: FloatArray
    lon_deg: FloatArray
    alt_m: FloatArray
    fix_quality: np.ndarray
    speed_m_s: FloatArray
    draught_kn: FloatArray
    depth_mm: FloatArray
    depth_from_wheel: np.ndarray
    faulted: np.ndarray
    pitch_deg: FloatArray | None = None
    roll_deg: FloatArray | None = None
    fah_mm: FloatArray | None = None
    rah_mm: FloatArray | None = None
    heading_deg: FloatArray | None = None
    fuel_l_h: FloatArray | None = None
    hdop: FloatArray | None = None
    satellites: np.ndarray | None = None
    #: the predicted IID and the depth wheel (NaN where absent), mm: with them the index's depth is
    #: :func:`processing.maps.depth.index_depth`'s (the wheel, else IID less the tine's compliance), not ``depth_mm``
    iid_mm: FloatArray | None = None
    aid_mm: FloatArray | None = None

    def __len__(self) -> int:
        return int(np.asarray(self.t_ns).size)


@dataclass(frozen=True)
class MapParams:
    """The tractor's geometry and every choice the maps depend on."""

    tine_behind_m: float = 2.8
    tine_right_m: float = 0.0
    antenna_height_m: float = 3.1
    antenna_ahead_m: float = 0.0
    width_m: float = 3.3
    tines: int = 5
    reference_depth_mm: float = 400.0
    reference_speed_m_s: float = 5.0 / 3.6
    #: who set the passes' depth (processing.maps.resistance.CONTROLS): the exponent is fitted under tlog's or
    #: the tractor's position control only; "auto" in the export: the recording's own (control_of)
    control: str = "tlog"
    cell_m: float = 5.0
    grid_m: float = 2.0
    exponent_block_m: float = 10.0
    #: the exponent is fitted on samples whose depth changes by at most this over ``steady_depth_window_s``
    max_depth_rate_mm_s: float = 20.0
    steady_depth_window_s: float = 1.0
    heading_window_m: float = 1.0
    yaw_window_s: float = 2.0
    zones: int = 3
    zone_layers: tuple[str, ...] = ("soil_resistance", "micro_relief", "roughness")
    seed: int = 0
    cleaning: CleaningRules = field(default_factory=CleaningRules)
    fit_rules: FitRules = FIT_RULES
    speed_term: SpeedTerm = field(default_factory=SpeedTerm)
    #: the tine's compliance where the field has no depth wheel to fit it on (mm per kN of draught)
    tine_compliance_mm_kn: float = 0.85
    confidence: ConfidenceRules = field(default_factory=ConfidenceRules)
    krige: KrigeParams = field(default_factory=KrigeParams)
    variogram: VariogramRules = field(default_factory=VariogramRules)
    method: str = "auto"  #: "auto" (kriging, IDW where no variogram) or "idw"
    workers: int = 2  #: surfaces interpolated at once (threads)


@dataclass
class FieldMaps:
    """Everything mapped for a field."""

    epsg: int
    params: MapParams
    exponent: ExponentFit
    cleaning: CleaningReport
    cells: dict[str, np.ndarray]
    grid: Grid
    plane: Plane | None
    surfaces: dict[str, Surface] = field(default_factory=dict)
    zones: Zones | None = None
    reference_alt_m: float = math.nan
    #: per sample: the cleaning's reason code (0 kept), the tine's position and the ground elevation (m)
    sample_code: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int8))
    tine_e_m: FloatArray = field(default_factory=lambda: np.zeros(0))
    tine_n_m: FloatArray = field(default_factory=lambda: np.zeros(0))
    ground_z_m: FloatArray = field(default_factory=lambda: np.zeros(0))
    #: the tine's compliance taken off the predicted IID where the depth wheel is not trusted (None: depth as given)
    compliance: Compliance | None = None

    def provenance(self) -> dict[str, str]:
        """What every export must say about how its numbers were made."""
        p = self.params
        out = {
            "tlog_cleaning": self.cleaning.describe(),
            "tlog_cleaning_rules": self.cleaning.rules,
            "tlog_exponent": f"{self.exponent.exponent:.4f}",
            "tlog_exponent_stderr": "" if math.isnan(self.exponent.stderr) else f"{self.exponent.stderr:.4f}",
            "tlog_exponent_source": self.exponent.source,
            "tlog_exponent_label": self.exponent.label,
            "tlog_index": (
                f"draught x ({p.reference_depth_mm:g} mm / depth)^n x g({p.reference_speed_m_s * 3.6:.2f} km/h)"
                f" / g(speed); {p.speed_term.describe()}"
            ),
            "tlog_position": (
                f"soil values at the tine: {p.tine_behind_m:g} m behind, {p.tine_right_m:g} m right of the antenna;"
                f" elevation and roughness at the tractor (antenna {p.antenna_height_m:g} m high, tilt corrected)"
            ),
            "tlog_depth": (
                "depth as given (depth wheel, else predicted IID)" if self.compliance is None
                else "depth wheel where trusted; " + self.compliance.describe()
            ),
            "tlog_confidence_rules": p.confidence.describe(),
            "tlog_crs": f"EPSG:{self.epsg}",
        }
        for name, s in self.surfaces.items():
            out[f"tlog_method_{name}"] = s.describe()
        if self.plane is not None:
            out["tlog_plane"] = (
                f"field plane removed for micro-relief: slope {self.plane.slope_pct:.2f} %, "
                f"reference altitude {self.reference_alt_m:.3f} m"
            )
        if self.zones is not None:
            out["tlog_zones"] = self.zones.describe()
        return out


def _opt(a: FloatArray | None, n: int, fill: float) -> FloatArray:
    return np.full(n, fill) if a is None else np.asarray(a, dtype=np.float64)


def map_field(s: WorkSamples, p: MapParams = MapParams(), surfaces: bool = True) -> FieldMaps:
    """The cells, surfaces and zones of one field's samples."""
    n = len(s)
    pid = np.asarray(s.pass_id, dtype=np.int64)
    lat, lon = np.asarray(s.lat_deg, dtype=np.float64), np.asarray(s.lon_deg, dtype=np.float64)
    placed = np.isfinite(lat) & np.isfinite(lon)
    if not (placed & (pid >= 0)).any():
        raise MapInputError("no sample in a pass has a GNSS position: nothing to map")
    sel = placed & (pid >= 0)
    epsg = utm_epsg(float(np.median(lat[sel])), float(np.median(lon[sel])))
    e, nn = to_utm(np.where(placed, lat, 0.0), np.where(placed, lon, 0.0), epsg)
    e, nn = np.where(placed, e, np.nan), np.where(placed, nn, np.nan)
    t_s = (np.asarray(s.t_ns, dtype=np.int64) - int(np.asarray(s.t_ns)[0])) / 1e9
    if s.heading_deg is None:
        steps = np.hypot(np.diff(e[sel]), np.diff(nn[sel])) if sel.sum() > 1 else np.zeros(1)
        step = float(np.nanmedian(steps)) if steps.size else 0.0
        half = max(1, round(p.heading_window_m / 2.0 / step)) if step > 0 else 1
        heading = heading_from_track(e, nn, half_window=half)
    else:
        heading = np.asarray(s.heading_deg, dtype=np.float64)
    te, tn = tine_position(e, nn, heading, p.tine_behind_m, p.tine_right_m)
    dt_s = float(np.median(np.diff(t_s))) if t_s.size > 1 else 1.0
    yaw = yaw_rate_deg_s(heading, t_s, max(1, round(p.yaw_window_s / 2.0 / max(dt_s, 1e-6))))
    pitch, roll = _opt(s.pitch_deg, n, 0.0), _opt(s.roll_deg, n, 0.0)
    faulted = np.asarray(s.faulted, dtype=bool)
    compliance = None
    if s.iid_mm is not None:
        aid = _opt(s.aid_mm, n, math.nan)
        wheel_ok = np.asarray(s.depth_from_wheel, dtype=bool)
        compliance = fit_compliance(s.iid_mm, aid, s.draught_kn, wheel_ok & (pid >= 0), p.tine_compliance_mm_kn)
        depth, _src = index_depth(s.iid_mm, aid, wheel_ok, s.draught_kn, compliance)
        s = dataclasses.replace(s, depth_mm=depth)
    code = clean(pid, s.depth_mm, faulted, yaw, s.speed_m_s, np.asarray(s.fix_quality), p.cleaning)
    code[~placed & (code == 0)] = CODE["no_value"]  # no position: no value on a map
    kept = code == 0
    # the exponent from steady depth only: while the linkage moves, the measured depth leads or lags
    # the tine's (hydraulics, compliance), and errors in depth flatten a log-log slope
    depth_a = np.asarray(s.depth_mm, dtype=np.float64)
    k_idx = np.arange(n)
    w = max(1, round(p.steady_depth_window_s / 2.0 / max(dt_s, 1e-6)))
    hi, lo = np.minimum(k_idx + w, n - 1), np.maximum(k_idx - w, 0)
    with np.errstate(invalid="ignore", divide="ignore"):
        rate = np.abs(depth_a[hi] - depth_a[lo]) / np.maximum(t_s[hi] - t_s[lo], 1e-9)
    fit_ok = kept & (rate <= p.max_depth_rate_mm_s)
    bx = np.floor(np.asarray(te) / p.exponent_block_m)
    by = np.floor(np.asarray(tn) / p.exponent_block_m)
    block = np.where(np.isfinite(bx) & np.isfinite(by), (bx - np.nanmin(bx)) * 1_000_003 + (by - np.nanmin(by)), -1)
    fit = fit_depth_exponent(
        np.asarray(s.draught_kn)[fit_ok],
        depth_a[fit_ok],
        np.asarray(s.speed_m_s)[fit_ok],
        block[fit_ok].astype(np.int64),
        p.control,
        p.reference_speed_m_s,
        p.speed_term,
        p.fit_rules,
    )
    index = np.asarray(
        resistance_index_kn(
            np.asarray(s.draught_kn, dtype=np.float64),
            np.asarray(s.depth_mm, dtype=np.float64),
            np.asarray(s.speed_m_s, dtype=np.float64),
            fit.exponent,
            p.reference_depth_mm,
            p.reference_speed_m_s,
            p.speed_term,
        )
    )
    code = trim(code, index, p.cleaning, segments(pid, np.asarray(te), np.asarray(tn), p.cleaning.trim_stretch_m))
    rep = report(code, p.cleaning)
    z = np.asarray(ground_elevation_m(np.asarray(s.alt_m, dtype=np.float64), p.antenna_height_m, pitch, roll,
                                      p.antenna_ahead_m))  # fmt: skip
    ge, gn = ground_point(e, nn, heading, p.antenna_height_m, pitch, roll)
    cells = make_cells(
        CellInputs(
            t_s, pid, np.asarray(te), np.asarray(tn), heading, code, index,
            np.asarray(s.draught_kn, dtype=np.float64), np.asarray(s.depth_mm, dtype=np.float64),
            np.asarray(s.speed_m_s, dtype=np.float64), np.asarray(s.depth_from_wheel, dtype=bool),
            np.asarray(s.fix_quality), faulted, np.asarray(ge), np.asarray(gn), z,
            _opt(s.fah_mm, n, math.nan), _opt(s.rah_mm, n, math.nan),
        ),
        p.cell_m, p.width_m, p.tines, p.reference_depth_mm, p.confidence,
    )  # fmt: skip
    if compliance is not None:
        # the depth of the cells the wheel did not measure is IID less the compliance: never raw IID
        cells["depth_source"] = np.where(cells["depth_source"] == "predicted", "iid-compliance", cells["depth_source"])
    plane: Plane | None = None
    ref_alt = math.nan
    elev = cells["elevation_m"]
    ok_z = np.isfinite(elev) & np.isfinite(cells["ground_e_m"])
    cells["micro_relief_mm"] = np.full(elev.size, np.nan)
    if int(ok_z.sum()) >= 3:
        try:
            plane = fit_plane(cells["ground_e_m"], cells["ground_n_m"], elev)
        except ValueError:
            plane = None
    if plane is not None:
        ref_alt = plane.z0_m
        cells["micro_relief_mm"] = detrended(cells["ground_e_m"], cells["ground_n_m"], elev, plane) * 1000.0
        cells["elevation_m"] = elev - ref_alt
        plane = Plane(0.0, plane.e0_m, plane.n0_m, plane.slope_e, plane.slope_n)
    xs = np.concatenate((cells["e_m"], cells["ground_e_m"]))
    ys = np.concatenate((cells["n_m"], cells["ground_n_m"]))
    grid = grid_for(xs, ys, epsg, p.grid_m, pad_m=p.krige.max_dist_m)
    maps = FieldMaps(epsg, p, fit, rep, cells, grid, plane, reference_alt_m=ref_alt, sample_code=code,
                     tine_e_m=np.asarray(te), tine_n_m=np.asarray(tn), ground_z_m=z, compliance=compliance)  # fmt: skip
    if surfaces:
        add_surfaces(maps)
    return maps


def add_surfaces(maps: FieldMaps) -> None:
    """Interpolate every layer of :data:`SURFACES` onto the field's grid, then the zones."""
    p, c, grid = maps.params, maps.cells, maps.grid
    masks: dict[str, np.ndarray] = {}
    for where, (xk, yk) in (("tine", ("e_m", "n_m")), ("tractor", ("ground_e_m", "ground_n_m"))):
        ok = np.isfinite(c[xk]) & np.isfinite(c[yk])
        masks[where] = (
            worked_mask(c[xk][ok], c[yk][ok], grid, p.krige.max_dist_m)
            if ok.any()
            else np.zeros((grid.ny, grid.nx), dtype=bool)
        )
    jobs = []
    for name, (column, unit, where) in SURFACES.items():
        if name == "relative_elevation":
            continue  # from the micro-relief below
        xk, yk = ("e_m", "n_m") if where == "tine" else ("ground_e_m", "ground_n_m")
        v = np.asarray(c[column], dtype=np.float64)
        if np.isfinite(v).any():
            jobs.append((name, unit, c[xk], c[yk], v, masks[where]))

    def one(job: tuple[str, str, FloatArray, FloatArray, FloatArray, np.ndarray]) -> Surface:
        name, unit, x, y, v, mask = job
        return interpolate(name, unit, x, y, v, grid, mask, p.krige, p.seed, p.variogram, p.method)

    # the layers are independent: one thread each up to ``workers``, each with one BLAS thread (the
    # per-tile systems are small; BLAS threads on top only fight for the cores)
    with threadpool_limits(limits=1, user_api="blas"):
        if p.workers > 1 and len(jobs) > 1:
            with ThreadPoolExecutor(max_workers=p.workers) as ex:
                done = list(ex.map(one, jobs))
        else:
            done = [one(j) for j in jobs]
    for s in done:
        maps.surfaces[s.name] = s
    mr = maps.surfaces.get("micro_relief")
    if mr is not None and maps.plane is not None:
        gx, gy = grid.centres()
        base = np.asarray(maps.plane.at(gx, gy), dtype=np.float64)
        maps.surfaces["relative_elevation"] = Surface(
            "relative_elevation", "m", grid, base + mr.values / 1000.0, mr.stderr / 1000.0, mr.method,
            mr.variogram, mr.stderr_kind, {"plane": f"field plane (slope {maps.plane.slope_pct:.2f} %) + micro-relief"},
        )  # fmt: skip
    layers = {k: maps.surfaces[k].values for k in p.zone_layers if k in maps.surfaces}
    if layers and p.zones > 0:
        try:
            maps.zones = zones(layers, p.zones, p.seed, grid.area_ha_per_node)
        except ValueError:
            maps.zones = None
