"""ISOXML TaskData (ISO 11783-10, version 4.3) for farm management software.

A folder holding:

- ``TASKDATA.XML``: ``ISO11783_TaskData`` (VersionMajor 4, VersionMinor 3,
  DataTransferOrigin 2: from the machine), a customer, farm and partfield
  (some terminals hide tasks without them), the device (``DVC``: the
  tractor and its implement as one device element ``DET`` with a process
  data object ``DPD`` per logged DDI, and a value presentation ``DVP`` for
  draught in kN), and a completed task ``TSK`` holding ``<TLG A="TLG00001" C="1"/>``.
  The task carries tlog's provenance as proprietary attributes
  (``P0_tlog_*``: the cleaning, the fitted exponent and how it was got; ISO
  wants P + a manufacturer code + _; tlog holds no code and writes 0).
- ``TLG00001.XML``: the ``TIM`` header (``A=""``, ``D="4"``: effective), a
  ``PTN`` whose empty attributes say what each binary record holds, and one
  ``DLV`` per value (``A`` the DDI in hex, ``B=""``, ``C`` the device element).
- ``TLG00001.BIN``: little-endian records: uint32 milliseconds since
  midnight (UTC) and uint16 days since 1980-01-01; int32 north and east
  (1e-7 degree) of the tine, int32 up (mm, the ground elevation under the
  tractor), uint8 position status (the GGA quality, which ISO's status codes
  follow: 0 none, 1 GNSS, 2 DGNSS, 4 RTK fixed, 5 RTK float...), uint16 HDOP
  (0.1) and uint8 satellites when the samples have them, uint32 GPS UTC time
  (ms) and uint16 GPS UTC date (days since 1980-01-01); then uint8 N and N
  pairs of (uint8 DLV index, int32 value). A value that is not known in a
  record (no depth, no draught) is left out of that record. PDOP is not
  measured, so the PTN has no ``E``.

Values logged (DDI: quantity, unit in the record):

| DDI | hex | quantity |
| --- | --- | --- |
| 141 | 008D | actual work state (1 in a pass, 0 not) |
| 52 | 0034 | actual tillage depth, mm |
| 397 | 018D | actual speed, mm/s |
| 149 | 0095 | instantaneous fuel consumption per time, mm^3/s |
| 57344 + 3840 = 61184 | EF00 | draught force, N (proprietary: ISO 11783-11 has no draught DDI) |
"""

from __future__ import annotations

import datetime as dt
from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np

from processing import __version__
from processing.maps import FieldMaps, WorkSamples

#: the proprietary DDI tlog logs draught under (57344-65534 is the proprietary range)
DRAUGHT_DDI = 0xEF00
DDIS = {"work_state": 141, "depth_mm": 52, "speed_mm_s": 397, "fuel_mm3_s": 149, "draught_n": DRAUGHT_DDI}
_EPOCH_1980 = dt.datetime(1980, 1, 1, tzinfo=dt.UTC)
_NS_PER_DAY = 86_400_000_000_000


def _records(samples: WorkSamples, maps: FieldMaps, period_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Indices of the samples logged (the first of each ``period_s``) and their values (n, 5), NaN: absent."""
    t = np.asarray(samples.t_ns, dtype=np.int64)
    if period_s > 0 and t.size:
        slot = (t - t[0]) // int(period_s * 1e9)
        keep = np.flatnonzero(np.r_[True, slot[1:] != slot[:-1]])
    else:
        keep = np.arange(t.size)
    pid = np.asarray(samples.pass_id)[keep]
    fuel = np.full(keep.size, np.nan) if samples.fuel_l_h is None else np.asarray(samples.fuel_l_h)[keep]
    vals = np.column_stack(
        (
            (pid >= 0).astype(np.float64),
            np.asarray(samples.depth_mm, dtype=np.float64)[keep],
            np.asarray(samples.speed_m_s, dtype=np.float64)[keep] * 1000.0,
            fuel * 1e6 / 3600.0,
            np.asarray(samples.draught_kn, dtype=np.float64)[keep] * 1000.0,
        )
    )
    return keep, vals


def _binary(samples: WorkSamples, maps: FieldMaps, keep: np.ndarray, vals: np.ndarray) -> bytes:
    from processing.maps.projection import from_utm

    t = np.asarray(samples.t_ns, dtype=np.int64)[keep]
    since = t - int(_EPOCH_1980.timestamp()) * 1_000_000_000
    days = (since // _NS_PER_DAY).astype(np.int64)
    ms = ((since % _NS_PER_DAY) // 1_000_000).astype(np.int64)
    lat, lon = from_utm(maps.tine_e_m[keep], maps.tine_n_m[keep], maps.epsg)
    placed = np.isfinite(lat) & np.isfinite(lon)
    up = np.where(np.isfinite(maps.ground_z_m[keep]), maps.ground_z_m[keep] * 1000.0, 0.0)
    status = np.asarray(samples.fix_quality)[keep].astype(np.int64)
    status = np.where((status >= 0) & (status <= 8), status, 15)
    status = np.where(placed, status, 0)
    fields: list[tuple[str, str]] = [("ms", "<u4"), ("days", "<u2"), ("north", "<i4"), ("east", "<i4"),
                                     ("up", "<i4"), ("status", "u1")]  # fmt: skip
    if samples.hdop is not None:
        fields.append(("hdop", "<u2"))
    if samples.satellites is not None:
        fields.append(("sats", "u1"))
    fields += [("gps_ms", "<u4"), ("gps_days", "<u2"), ("count", "u1")]
    present = np.isfinite(vals)
    ints = np.where(present, np.round(np.where(present, vals, 0.0)), 0.0)
    ints = np.clip(ints, -(2**31), 2**31 - 1).astype(np.int64)
    head = np.zeros(keep.size, dtype=fields)
    head["ms"], head["days"] = ms, days
    head["north"] = np.where(placed, np.round(np.where(placed, lat, 0.0) * 1e7), 0).astype(np.int64)
    head["east"] = np.where(placed, np.round(np.where(placed, lon, 0.0) * 1e7), 0).astype(np.int64)
    head["up"] = np.round(up).astype(np.int64)
    head["status"] = status
    if samples.hdop is not None:
        hd = np.asarray(samples.hdop, dtype=np.float64)[keep]
        head["hdop"] = np.where(np.isfinite(hd), np.clip(np.round(hd * 10), 0, 999), 999).astype(np.int64)
    if samples.satellites is not None:
        head["sats"] = np.clip(np.asarray(samples.satellites)[keep], 0, 254)
    head["gps_ms"], head["gps_days"] = ms, days
    head["count"] = present.sum(axis=1)
    # records differ in length (absent values are left out): group by which values are present
    out = bytearray()
    pattern = present @ (1 << np.arange(vals.shape[1]))
    order_parts: list[tuple[int, bytes]] = []
    for pat in np.unique(pattern).tolist():
        rows = np.flatnonzero(pattern == pat)
        cols = [j for j in range(vals.shape[1]) if pat >> j & 1]
        pair_t = [(f"i{j}", "u1") if k % 2 == 0 else (f"v{j}", "<i4") for j in cols for k in range(2)]
        rec = np.zeros(rows.size, dtype=[("h", head.dtype), *pair_t])
        rec["h"] = head[rows]
        for j in cols:
            rec[f"i{j}"] = j
            rec[f"v{j}"] = ints[rows, j]
        size = rec.dtype.itemsize
        buf = rec.tobytes()
        order_parts.extend((int(r), buf[i * size : (i + 1) * size]) for i, r in enumerate(rows.tolist()))
    order_parts.sort(key=lambda p: p[0])
    for _r, b in order_parts:
        out += b
    return bytes(out)


def _attr(**kv: str | int | float) -> str:
    return " ".join(f"{k}={quoteattr(str(v))}" for k, v in kv.items())


def write_taskdata(
    samples: WorkSamples,
    maps: FieldMaps,
    folder: str | Path,
    field_name: str = "field",
    task_name: str = "sub-soiling",
    period_s: float = 1.0,
    device_name: str = "tlog tractor + sub-soiler",
    software_version: str = __version__,
) -> dict[str, int]:
    """Write TASKDATA.XML, TLG00001.XML and TLG00001.BIN into ``folder``; records written and bytes."""
    out = Path(folder)
    out.mkdir(parents=True, exist_ok=True)
    keep, vals = _records(samples, maps, period_s)
    binary = _binary(samples, maps, keep, vals)
    (out / "TLG00001.BIN").write_bytes(binary)
    ptn = {"A": "", "B": "", "C": "", "D": ""}
    if samples.hdop is not None:
        ptn["F"] = ""
    if samples.satellites is not None:
        ptn["G"] = ""
    ptn.update({"H": "", "I": ""})
    dlvs = "\n".join(f'  <DLV A="{ddi:04X}" B="" C="DET-1"/>' for ddi in DDIS.values())
    (out / "TLG00001.XML").write_text(
        f'<?xml version="1.0" encoding="UTF-8"?>\n<TIM A="" D="4">\n  <PTN {_attr(**ptn)}/>\n{dlvs}\n</TIM>\n',
        encoding="utf-8",
    )
    prov = maps.provenance()
    proprietary = {
        "P0_tlog_exponent": f"{maps.exponent.exponent:.4f}",
        "P0_tlog_exponent_stderr": prov["tlog_exponent_stderr"],
        "P0_tlog_exponent_source": maps.exponent.source,
        "P0_tlog_exponent_label": maps.exponent.label,
        "P0_tlog_cleaning": maps.cleaning.describe(),
        "P0_tlog_cleaning_rules": maps.cleaning.rules,
        "P0_tlog_index": prov["tlog_index"],
        "P0_tlog_position": prov["tlog_position"],
        "P0_tlog_draught_ddi": f"{DRAUGHT_DDI} (0x{DRAUGHT_DDI:04X}) draught force, N",
    }
    area_m2 = round(float(np.nansum(maps.cells["length_m"])) * maps.params.width_m)
    dpd_names = {141: "Actual Work State", 52: "Actual Tillage Depth", 397: "Actual Speed",
                 149: "Instantaneous Fuel Consumption per Time", DRAUGHT_DDI: "Draught force (tlog)"}  # fmt: skip
    dpds = []
    dors = []
    for i, ddi in enumerate(DDIS.values(), start=1):
        extra = ' F="1"' if ddi == DRAUGHT_DDI else ""
        dpds.append(f'    <DPD A="{i + 1}" B="{ddi:04X}" C="1" D="1" E={quoteattr(dpd_names[ddi])}{extra}/>')
        dors.append(f'      <DOR A="{i + 1}"/>')
    comment = "\n".join(f"  {k}: {v}" for k, v in prov.items()).replace("--", "- -")
    xml = (
        '<?xml version="1.0" encoding="UTF-8"?>\n'
        f"<!-- written by tlog. Provenance:\n{comment}\n-->\n"
        f'<ISO11783_TaskData VersionMajor="4" VersionMinor="3" ManagementSoftwareManufacturer="tlog" '
        f'ManagementSoftwareVersion={quoteattr(software_version)} DataTransferOrigin="2">\n'
        '  <CTR A="CTR-1" B="tlog"/>\n'
        '  <FRM A="FRM-1" B="tlog" I="CTR-1"/>\n'
        f'  <PFD A="PFD-1" C={quoteattr(field_name)} D="{max(area_m2, 0)}" E="CTR-1" F="FRM-1"/>\n'
        f'  <DVC A="DVC-1" B={quoteattr(device_name)} C={quoteattr(software_version)} D="A000860020800001" '
        'F="00000000000001" G="FF000000406E65">\n'
        f'    <DET A="DET-1" B="1" C="1" D={quoteattr(device_name)} E="0" F="0">\n'
        + "\n".join(dors)
        + "\n    </DET>\n"
        + "\n".join(dpds)
        + '\n    <DVP A="1" B="0" C="0.001" D="2" E="kN"/>\n'
        "  </DVC>\n"
        f'  <TSK A="TSK-1" B={quoteattr(task_name)} C="CTR-1" D="FRM-1" E="PFD-1" G="4" {_attr(**proprietary)}>\n'
        '    <TLG A="TLG00001" C="1"/>\n'
        "  </TSK>\n"
        "</ISO11783_TaskData>\n"
    )
    (out / "TASKDATA.XML").write_text(xml, encoding="utf-8")
    return {"records": int(keep.size), "bin_bytes": len(binary)}
