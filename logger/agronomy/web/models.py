"""The API's response shapes, for its OpenAPI document (the handlers build
plain JSON; the tests check every response against these with schemathesis)."""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, ConfigDict

Num = float | int | None


class Problem(BaseModel):
    """Why a request was refused."""

    detail: str


class Invalid(BaseModel):
    """A path or query value that does not validate: a message, and each problem where it is."""

    model_config = ConfigDict(extra="allow")
    error: str
    detail: list[dict[str, Any]]


class Open(BaseModel):
    model_config = ConfigDict(extra="allow")


class LayerInfo(BaseModel):
    name: str
    label: str
    unit: str
    diverging: bool
    percent: bool
    available: bool
    reason: str
    cells: int
    surface: bool
    surface_available: bool
    surface_reason: str


class ExportInfo(BaseModel):
    kind: str
    label: str
    media_type: str
    available: bool
    note: str
    scope: Literal["field", "selection"]


class SeasonInfo(BaseModel):
    season: int
    passes: int
    worked_area_ha: float | None
    first_utc: str | None
    last_utc: str | None
    start_utc: str | None
    end_utc: str | None


class FieldInfo(BaseModel):
    id: int
    name: str
    label: str
    passes: int
    recordings: int
    farm: str
    boundary: bool
    #: the boundary's area (None without one)
    area_ha: float | None
    #: the area the field's passes worked
    worked_area_ha: float | None
    first_utc: str | None
    last_utc: str | None
    bounds: list[list[float]] | None
    seasons: list[SeasonInfo] = []


class FieldDetail(BaseModel):
    field: FieldInfo
    layers: list[LayerInfo]
    exports: list[ExportInfo]
    seasons: list[int]
    season_rule: str


class Info(BaseModel):
    tlog_version: str
    database: str
    dialect: str
    recordings: str | None
    token_required: bool
    #: an office database (every tractor's passes; GET /api/v1/tractors has each one's link and sync)
    office: bool
    layers: list[LayerInfo]
    exports: list[ExportInfo]


class FileRef(Open):
    id: int
    name: str


class Session(Open):
    session_id: str
    field_id: int
    field: str
    passes: int
    files: list[FileRef]


class PassRow(Open):
    id: int
    field_id: int
    field: str | None
    number: int
    t_start_ns: int
    start_utc: str | None
    work_mode: str
    hitch: str
    tractor: str


class NewestPass(BaseModel):
    id: int
    number: int
    field: str
    start_utc: str | None
    end_utc: str | None


class OfficeState(BaseModel):
    """What the office knows of a tractor (``tlog fleet status``)."""

    link: str
    link_downs: int
    last_seen_utc: str | None
    pending_files: int | None
    pending_bytes: int | None
    pending_passes: int | None
    reported_utc: str | None
    last_sync_utc: str | None
    files: int
    live_messages: int
    live_missing: int


class TractorInfo(BaseModel):
    tractor: str
    passes: int
    newest_pass: NewestPass | None
    #: only over an office database
    office: OfficeState | None


class PassList(BaseModel):
    total: int
    offset: int
    limit: int
    sort: str
    order: Literal["asc", "desc"]
    passes: list[PassRow]


class SessionDetail(BaseModel):
    session: Session
    passes: list[PassRow]


class Series(Open):
    available: bool


class PassDetail(BaseModel):
    summary: dict[str, Any]
    files: list[dict[str, Any]]
    series: Series


class CompareRow(BaseModel):
    key: str
    label: str
    unit: str
    values: list[Num]
    diff: list[Num]


class Comparison(BaseModel):
    passes: list[dict[str, Any]]
    rows: list[CompareRow]


class FeatureCollection(Open):
    type: Literal["FeatureCollection"]
    features: list[dict[str, Any]]
