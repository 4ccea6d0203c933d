from google.protobuf.internal import containers as _containers
from google.protobuf.internal import enum_type_wrapper as _enum_type_wrapper
from google.protobuf import descriptor as _descriptor
from google.protobuf import message as _message
from collections.abc import Iterable as _Iterable, Mapping as _Mapping
from typing import ClassVar as _ClassVar, Optional as _Optional, Union as _Union

DESCRIPTOR: _descriptor.FileDescriptor

class EventKind(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    EVENT_KIND_UNSPECIFIED: _ClassVar[EventKind]
    PASS_STARTED: _ClassVar[EventKind]
    PASS_ENDED: _ClassVar[EventKind]
    FAULT_RAISED: _ClassVar[EventKind]
    FAULT_CLEARED: _ClassVar[EventKind]
    MODE_CHANGED: _ClassVar[EventKind]
    SETTINGS_CHANGED: _ClassVar[EventKind]
    REJECTED_INPUT: _ClassVar[EventKind]
    SOURCE_RESTARTED: _ClassVar[EventKind]
    CLOCK_STEPPED: _ClassVar[EventKind]
    NODE_EXITED: _ClassVar[EventKind]
    NODE_RESTARTED: _ClassVar[EventKind]
    VALVE_FALLBACK: _ClassVar[EventKind]
    VALVE_ENGAGED: _ClassVar[EventKind]
EVENT_KIND_UNSPECIFIED: EventKind
PASS_STARTED: EventKind
PASS_ENDED: EventKind
FAULT_RAISED: EventKind
FAULT_CLEARED: EventKind
MODE_CHANGED: EventKind
SETTINGS_CHANGED: EventKind
REJECTED_INPUT: EventKind
SOURCE_RESTARTED: EventKind
CLOCK_STEPPED: EventKind
NODE_EXITED: EventKind
NODE_RESTARTED: EventKind
VALVE_FALLBACK: EventKind
VALVE_ENGAGED: EventKind

class BlockHeader(_message.Message):
    __slots__ = ("tractor", "seq", "t0_ns", "period_ns", "n_samples", "source")
    TRACTOR_FIELD_NUMBER: _ClassVar[int]
    SEQ_FIELD_NUMBER: _ClassVar[int]
    T0_NS_FIELD_NUMBER: _ClassVar[int]
    PERIOD_NS_FIELD_NUMBER: _ClassVar[int]
    N_SAMPLES_FIELD_NUMBER: _ClassVar[int]
    SOURCE_FIELD_NUMBER: _ClassVar[int]
    tractor: str
    seq: int
    t0_ns: int
    period_ns: int
    n_samples: int
    source: str
    def __init__(self, tractor: _Optional[str] = ..., seq: _Optional[int] = ..., t0_ns: _Optional[int] = ..., period_ns: _Optional[int] = ..., n_samples: _Optional[int] = ..., source: _Optional[str] = ...) -> None: ...

class Channel(_message.Message):
    __slots__ = ("name", "unit", "raw_unit", "raw_scale", "raw_offset", "raw_counts", "value", "flag_index", "flag_bits")
    NAME_FIELD_NUMBER: _ClassVar[int]
    UNIT_FIELD_NUMBER: _ClassVar[int]
    RAW_UNIT_FIELD_NUMBER: _ClassVar[int]
    RAW_SCALE_FIELD_NUMBER: _ClassVar[int]
    RAW_OFFSET_FIELD_NUMBER: _ClassVar[int]
    RAW_COUNTS_FIELD_NUMBER: _ClassVar[int]
    VALUE_FIELD_NUMBER: _ClassVar[int]
    FLAG_INDEX_FIELD_NUMBER: _ClassVar[int]
    FLAG_BITS_FIELD_NUMBER: _ClassVar[int]
    name: str
    unit: str
    raw_unit: str
    raw_scale: float
    raw_offset: float
    raw_counts: _containers.RepeatedScalarFieldContainer[int]
    value: _containers.RepeatedScalarFieldContainer[float]
    flag_index: _containers.RepeatedScalarFieldContainer[int]
    flag_bits: _containers.RepeatedScalarFieldContainer[int]
    def __init__(self, name: _Optional[str] = ..., unit: _Optional[str] = ..., raw_unit: _Optional[str] = ..., raw_scale: _Optional[float] = ..., raw_offset: _Optional[float] = ..., raw_counts: _Optional[_Iterable[int]] = ..., value: _Optional[_Iterable[float]] = ..., flag_index: _Optional[_Iterable[int]] = ..., flag_bits: _Optional[_Iterable[int]] = ...) -> None: ...

class DraughtPins(_message.Message):
    __slots__ = ("header", "left", "right", "supply_v")
    HEADER_FIELD_NUMBER: _ClassVar[int]
    LEFT_FIELD_NUMBER: _ClassVar[int]
    RIGHT_FIELD_NUMBER: _ClassVar[int]
    SUPPLY_V_FIELD_NUMBER: _ClassVar[int]
    header: BlockHeader
    left: Channel
    right: Channel
    supply_v: float
    def __init__(self, header: _Optional[_Union[BlockHeader, _Mapping]] = ..., left: _Optional[_Union[Channel, _Mapping]] = ..., right: _Optional[_Union[Channel, _Mapping]] = ..., supply_v: _Optional[float] = ...) -> None: ...

class StrainLinks(_message.Message):
    __slots__ = ("header", "top_link", "left_lift_rod", "right_lift_rod", "excitation_v")
    HEADER_FIELD_NUMBER: _ClassVar[int]
    TOP_LINK_FIELD_NUMBER: _ClassVar[int]
    LEFT_LIFT_ROD_FIELD_NUMBER: _ClassVar[int]
    RIGHT_LIFT_ROD_FIELD_NUMBER: _ClassVar[int]
    EXCITATION_V_FIELD_NUMBER: _ClassVar[int]
    header: BlockHeader
    top_link: Channel
    left_lift_rod: Channel
    right_lift_rod: Channel
    excitation_v: float
    def __init__(self, header: _Optional[_Union[BlockHeader, _Mapping]] = ..., top_link: _Optional[_Union[Channel, _Mapping]] = ..., left_lift_rod: _Optional[_Union[Channel, _Mapping]] = ..., right_lift_rod: _Optional[_Union[Channel, _Mapping]] = ..., excitation_v: _Optional[float] = ...) -> None: ...

class Potentiometers(_message.Message):
    __slots__ = ("header", "linkage_position", "front_axle_height", "rear_axle_height", "depth_wheel")
    HEADER_FIELD_NUMBER: _ClassVar[int]
    LINKAGE_POSITION_FIELD_NUMBER: _ClassVar[int]
    FRONT_AXLE_HEIGHT_FIELD_NUMBER: _ClassVar[int]
    REAR_AXLE_HEIGHT_FIELD_NUMBER: _ClassVar[int]
    DEPTH_WHEEL_FIELD_NUMBER: _ClassVar[int]
    header: BlockHeader
    linkage_position: Channel
    front_axle_height: Channel
    rear_axle_height: Channel
    depth_wheel: Channel
    def __init__(self, header: _Optional[_Union[BlockHeader, _Mapping]] = ..., linkage_position: _Optional[_Union[Channel, _Mapping]] = ..., front_axle_height: _Optional[_Union[Channel, _Mapping]] = ..., rear_axle_height: _Optional[_Union[Channel, _Mapping]] = ..., depth_wheel: _Optional[_Union[Channel, _Mapping]] = ...) -> None: ...

class Encoders(_message.Message):
    __slots__ = ("header", "front_offside", "front_nearside", "rear_offside", "rear_nearside", "ground_wheel")
    HEADER_FIELD_NUMBER: _ClassVar[int]
    FRONT_OFFSIDE_FIELD_NUMBER: _ClassVar[int]
    FRONT_NEARSIDE_FIELD_NUMBER: _ClassVar[int]
    REAR_OFFSIDE_FIELD_NUMBER: _ClassVar[int]
    REAR_NEARSIDE_FIELD_NUMBER: _ClassVar[int]
    GROUND_WHEEL_FIELD_NUMBER: _ClassVar[int]
    header: BlockHeader
    front_offside: Channel
    front_nearside: Channel
    rear_offside: Channel
    rear_nearside: Channel
    ground_wheel: Channel
    def __init__(self, header: _Optional[_Union[BlockHeader, _Mapping]] = ..., front_offside: _Optional[_Union[Channel, _Mapping]] = ..., front_nearside: _Optional[_Union[Channel, _Mapping]] = ..., rear_offside: _Optional[_Union[Channel, _Mapping]] = ..., rear_nearside: _Optional[_Union[Channel, _Mapping]] = ..., ground_wheel: _Optional[_Union[Channel, _Mapping]] = ...) -> None: ...

class FuelMeter(_message.Message):
    __slots__ = ("header", "flow")
    HEADER_FIELD_NUMBER: _ClassVar[int]
    FLOW_FIELD_NUMBER: _ClassVar[int]
    header: BlockHeader
    flow: Channel
    def __init__(self, header: _Optional[_Union[BlockHeader, _Mapping]] = ..., flow: _Optional[_Union[Channel, _Mapping]] = ...) -> None: ...

class GnssFix(_message.Message):
    __slots__ = ("header", "time_utc_ns", "lat_deg", "lon_deg", "alt_m", "fix_quality", "satellites", "hdop", "speed_m_s", "track_deg", "flag_bits", "nmea")
    HEADER_FIELD_NUMBER: _ClassVar[int]
    TIME_UTC_NS_FIELD_NUMBER: _ClassVar[int]
    LAT_DEG_FIELD_NUMBER: _ClassVar[int]
    LON_DEG_FIELD_NUMBER: _ClassVar[int]
    ALT_M_FIELD_NUMBER: _ClassVar[int]
    FIX_QUALITY_FIELD_NUMBER: _ClassVar[int]
    SATELLITES_FIELD_NUMBER: _ClassVar[int]
    HDOP_FIELD_NUMBER: _ClassVar[int]
    SPEED_M_S_FIELD_NUMBER: _ClassVar[int]
    TRACK_DEG_FIELD_NUMBER: _ClassVar[int]
    FLAG_BITS_FIELD_NUMBER: _ClassVar[int]
    NMEA_FIELD_NUMBER: _ClassVar[int]
    header: BlockHeader
    time_utc_ns: int
    lat_deg: float
    lon_deg: float
    alt_m: float
    fix_quality: int
    satellites: int
    hdop: float
    speed_m_s: float
    track_deg: float
    flag_bits: int
    nmea: _containers.RepeatedScalarFieldContainer[str]
    def __init__(self, header: _Optional[_Union[BlockHeader, _Mapping]] = ..., time_utc_ns: _Optional[int] = ..., lat_deg: _Optional[float] = ..., lon_deg: _Optional[float] = ..., alt_m: _Optional[float] = ..., fix_quality: _Optional[int] = ..., satellites: _Optional[int] = ..., hdop: _Optional[float] = ..., speed_m_s: _Optional[float] = ..., track_deg: _Optional[float] = ..., flag_bits: _Optional[int] = ..., nmea: _Optional[_Iterable[str]] = ...) -> None: ...

class DerivedState(_message.Message):
    __slots__ = ("tractor", "seq", "t_ns", "fx_kn", "fy_kn", "dzf_kn", "dzr_kn", "pitch_deg", "sinkage_mm", "aid_mm", "iid_mm", "depth_mm", "slip_front", "slip_rear", "dbp_kw", "pde", "fuel_l_h", "work_rate_ha_h", "fuel_l_ha", "speed_m_s", "alpha_deg", "active_faults", "advice", "work_mode", "set_depth_mm", "enabled", "lowered", "engine_kw", "pde_engine", "depth_std_mm", "no_depth_wheel")
    TRACTOR_FIELD_NUMBER: _ClassVar[int]
    SEQ_FIELD_NUMBER: _ClassVar[int]
    T_NS_FIELD_NUMBER: _ClassVar[int]
    FX_KN_FIELD_NUMBER: _ClassVar[int]
    FY_KN_FIELD_NUMBER: _ClassVar[int]
    DZF_KN_FIELD_NUMBER: _ClassVar[int]
    DZR_KN_FIELD_NUMBER: _ClassVar[int]
    PITCH_DEG_FIELD_NUMBER: _ClassVar[int]
    SINKAGE_MM_FIELD_NUMBER: _ClassVar[int]
    AID_MM_FIELD_NUMBER: _ClassVar[int]
    IID_MM_FIELD_NUMBER: _ClassVar[int]
    DEPTH_MM_FIELD_NUMBER: _ClassVar[int]
    SLIP_FRONT_FIELD_NUMBER: _ClassVar[int]
    SLIP_REAR_FIELD_NUMBER: _ClassVar[int]
    DBP_KW_FIELD_NUMBER: _ClassVar[int]
    PDE_FIELD_NUMBER: _ClassVar[int]
    FUEL_L_H_FIELD_NUMBER: _ClassVar[int]
    WORK_RATE_HA_H_FIELD_NUMBER: _ClassVar[int]
    FUEL_L_HA_FIELD_NUMBER: _ClassVar[int]
    SPEED_M_S_FIELD_NUMBER: _ClassVar[int]
    ALPHA_DEG_FIELD_NUMBER: _ClassVar[int]
    ACTIVE_FAULTS_FIELD_NUMBER: _ClassVar[int]
    ADVICE_FIELD_NUMBER: _ClassVar[int]
    WORK_MODE_FIELD_NUMBER: _ClassVar[int]
    SET_DEPTH_MM_FIELD_NUMBER: _ClassVar[int]
    ENABLED_FIELD_NUMBER: _ClassVar[int]
    LOWERED_FIELD_NUMBER: _ClassVar[int]
    ENGINE_KW_FIELD_NUMBER: _ClassVar[int]
    PDE_ENGINE_FIELD_NUMBER: _ClassVar[int]
    DEPTH_STD_MM_FIELD_NUMBER: _ClassVar[int]
    NO_DEPTH_WHEEL_FIELD_NUMBER: _ClassVar[int]
    tractor: str
    seq: int
    t_ns: int
    fx_kn: float
    fy_kn: float
    dzf_kn: float
    dzr_kn: float
    pitch_deg: float
    sinkage_mm: float
    aid_mm: float
    iid_mm: float
    depth_mm: float
    slip_front: float
    slip_rear: float
    dbp_kw: float
    pde: float
    fuel_l_h: float
    work_rate_ha_h: float
    fuel_l_ha: float
    speed_m_s: float
    alpha_deg: float
    active_faults: _containers.RepeatedScalarFieldContainer[str]
    advice: _containers.RepeatedScalarFieldContainer[str]
    work_mode: str
    set_depth_mm: float
    enabled: bool
    lowered: bool
    engine_kw: float
    pde_engine: bool
    depth_std_mm: float
    no_depth_wheel: bool
    def __init__(self, tractor: _Optional[str] = ..., seq: _Optional[int] = ..., t_ns: _Optional[int] = ..., fx_kn: _Optional[float] = ..., fy_kn: _Optional[float] = ..., dzf_kn: _Optional[float] = ..., dzr_kn: _Optional[float] = ..., pitch_deg: _Optional[float] = ..., sinkage_mm: _Optional[float] = ..., aid_mm: _Optional[float] = ..., iid_mm: _Optional[float] = ..., depth_mm: _Optional[float] = ..., slip_front: _Optional[float] = ..., slip_rear: _Optional[float] = ..., dbp_kw: _Optional[float] = ..., pde: _Optional[float] = ..., fuel_l_h: _Optional[float] = ..., work_rate_ha_h: _Optional[float] = ..., fuel_l_ha: _Optional[float] = ..., speed_m_s: _Optional[float] = ..., alpha_deg: _Optional[float] = ..., active_faults: _Optional[_Iterable[str]] = ..., advice: _Optional[_Iterable[str]] = ..., work_mode: _Optional[str] = ..., set_depth_mm: _Optional[float] = ..., enabled: _Optional[bool] = ..., lowered: _Optional[bool] = ..., engine_kw: _Optional[float] = ..., pde_engine: _Optional[bool] = ..., depth_std_mm: _Optional[float] = ..., no_depth_wheel: _Optional[bool] = ...) -> None: ...

class ValveCommand(_message.Message):
    __slots__ = ("tractor", "seq", "t_ns", "command_v", "active", "holding", "correcting", "depth_mm", "set_depth_mm", "work_mode", "band_lo_mm", "band_hi_mm", "feedforward_mm", "input_t_ns")
    TRACTOR_FIELD_NUMBER: _ClassVar[int]
    SEQ_FIELD_NUMBER: _ClassVar[int]
    T_NS_FIELD_NUMBER: _ClassVar[int]
    COMMAND_V_FIELD_NUMBER: _ClassVar[int]
    ACTIVE_FIELD_NUMBER: _ClassVar[int]
    HOLDING_FIELD_NUMBER: _ClassVar[int]
    CORRECTING_FIELD_NUMBER: _ClassVar[int]
    DEPTH_MM_FIELD_NUMBER: _ClassVar[int]
    SET_DEPTH_MM_FIELD_NUMBER: _ClassVar[int]
    WORK_MODE_FIELD_NUMBER: _ClassVar[int]
    BAND_LO_MM_FIELD_NUMBER: _ClassVar[int]
    BAND_HI_MM_FIELD_NUMBER: _ClassVar[int]
    FEEDFORWARD_MM_FIELD_NUMBER: _ClassVar[int]
    INPUT_T_NS_FIELD_NUMBER: _ClassVar[int]
    tractor: str
    seq: int
    t_ns: int
    command_v: float
    active: bool
    holding: bool
    correcting: bool
    depth_mm: float
    set_depth_mm: float
    work_mode: str
    band_lo_mm: float
    band_hi_mm: float
    feedforward_mm: float
    input_t_ns: int
    def __init__(self, tractor: _Optional[str] = ..., seq: _Optional[int] = ..., t_ns: _Optional[int] = ..., command_v: _Optional[float] = ..., active: _Optional[bool] = ..., holding: _Optional[bool] = ..., correcting: _Optional[bool] = ..., depth_mm: _Optional[float] = ..., set_depth_mm: _Optional[float] = ..., work_mode: _Optional[str] = ..., band_lo_mm: _Optional[float] = ..., band_hi_mm: _Optional[float] = ..., feedforward_mm: _Optional[float] = ..., input_t_ns: _Optional[int] = ...) -> None: ...

class Event(_message.Message):
    __slots__ = ("tractor", "seq", "t_ns", "kind", "channel", "flag_bits", "work_mode", "set_depth_mm", "enabled", "pass_id", "text")
    TRACTOR_FIELD_NUMBER: _ClassVar[int]
    SEQ_FIELD_NUMBER: _ClassVar[int]
    T_NS_FIELD_NUMBER: _ClassVar[int]
    KIND_FIELD_NUMBER: _ClassVar[int]
    CHANNEL_FIELD_NUMBER: _ClassVar[int]
    FLAG_BITS_FIELD_NUMBER: _ClassVar[int]
    WORK_MODE_FIELD_NUMBER: _ClassVar[int]
    SET_DEPTH_MM_FIELD_NUMBER: _ClassVar[int]
    ENABLED_FIELD_NUMBER: _ClassVar[int]
    PASS_ID_FIELD_NUMBER: _ClassVar[int]
    TEXT_FIELD_NUMBER: _ClassVar[int]
    tractor: str
    seq: int
    t_ns: int
    kind: EventKind
    channel: str
    flag_bits: int
    work_mode: str
    set_depth_mm: float
    enabled: bool
    pass_id: int
    text: str
    def __init__(self, tractor: _Optional[str] = ..., seq: _Optional[int] = ..., t_ns: _Optional[int] = ..., kind: _Optional[_Union[EventKind, str]] = ..., channel: _Optional[str] = ..., flag_bits: _Optional[int] = ..., work_mode: _Optional[str] = ..., set_depth_mm: _Optional[float] = ..., enabled: _Optional[bool] = ..., pass_id: _Optional[int] = ..., text: _Optional[str] = ...) -> None: ...

class ControlRequest(_message.Message):
    __slots__ = ("work_mode", "set_depth_mm", "enabled", "origin")
    WORK_MODE_FIELD_NUMBER: _ClassVar[int]
    SET_DEPTH_MM_FIELD_NUMBER: _ClassVar[int]
    ENABLED_FIELD_NUMBER: _ClassVar[int]
    ORIGIN_FIELD_NUMBER: _ClassVar[int]
    work_mode: str
    set_depth_mm: float
    enabled: bool
    origin: str
    def __init__(self, work_mode: _Optional[str] = ..., set_depth_mm: _Optional[float] = ..., enabled: _Optional[bool] = ..., origin: _Optional[str] = ...) -> None: ...

class Rejected(_message.Message):
    __slots__ = ("t_ns", "key", "payload", "error")
    T_NS_FIELD_NUMBER: _ClassVar[int]
    KEY_FIELD_NUMBER: _ClassVar[int]
    PAYLOAD_FIELD_NUMBER: _ClassVar[int]
    ERROR_FIELD_NUMBER: _ClassVar[int]
    t_ns: int
    key: str
    payload: bytes
    error: str
    def __init__(self, t_ns: _Optional[int] = ..., key: _Optional[str] = ..., payload: _Optional[bytes] = ..., error: _Optional[str] = ...) -> None: ...

class CanFrame(_message.Message):
    __slots__ = ("t_ns", "can_id", "extended", "data", "priority", "pgn", "source_address", "destination_address", "origin")
    T_NS_FIELD_NUMBER: _ClassVar[int]
    CAN_ID_FIELD_NUMBER: _ClassVar[int]
    EXTENDED_FIELD_NUMBER: _ClassVar[int]
    DATA_FIELD_NUMBER: _ClassVar[int]
    PRIORITY_FIELD_NUMBER: _ClassVar[int]
    PGN_FIELD_NUMBER: _ClassVar[int]
    SOURCE_ADDRESS_FIELD_NUMBER: _ClassVar[int]
    DESTINATION_ADDRESS_FIELD_NUMBER: _ClassVar[int]
    ORIGIN_FIELD_NUMBER: _ClassVar[int]
    t_ns: int
    can_id: int
    extended: bool
    data: bytes
    priority: int
    pgn: int
    source_address: int
    destination_address: int
    origin: str
    def __init__(self, t_ns: _Optional[int] = ..., can_id: _Optional[int] = ..., extended: _Optional[bool] = ..., data: _Optional[bytes] = ..., priority: _Optional[int] = ..., pgn: _Optional[int] = ..., source_address: _Optional[int] = ..., destination_address: _Optional[int] = ..., origin: _Optional[str] = ...) -> None: ...

class J1939Signal(_message.Message):
    __slots__ = ("name", "value", "raw", "unit", "flag_bits")
    NAME_FIELD_NUMBER: _ClassVar[int]
    VALUE_FIELD_NUMBER: _ClassVar[int]
    RAW_FIELD_NUMBER: _ClassVar[int]
    UNIT_FIELD_NUMBER: _ClassVar[int]
    FLAG_BITS_FIELD_NUMBER: _ClassVar[int]
    name: str
    value: float
    raw: int
    unit: str
    flag_bits: int
    def __init__(self, name: _Optional[str] = ..., value: _Optional[float] = ..., raw: _Optional[int] = ..., unit: _Optional[str] = ..., flag_bits: _Optional[int] = ...) -> None: ...

class J1939Message(_message.Message):
    __slots__ = ("t_ns", "pgn", "name", "source_address", "priority", "signals")
    T_NS_FIELD_NUMBER: _ClassVar[int]
    PGN_FIELD_NUMBER: _ClassVar[int]
    NAME_FIELD_NUMBER: _ClassVar[int]
    SOURCE_ADDRESS_FIELD_NUMBER: _ClassVar[int]
    PRIORITY_FIELD_NUMBER: _ClassVar[int]
    SIGNALS_FIELD_NUMBER: _ClassVar[int]
    t_ns: int
    pgn: int
    name: str
    source_address: int
    priority: int
    signals: _containers.RepeatedCompositeFieldContainer[J1939Signal]
    def __init__(self, t_ns: _Optional[int] = ..., pgn: _Optional[int] = ..., name: _Optional[str] = ..., source_address: _Optional[int] = ..., priority: _Optional[int] = ..., signals: _Optional[_Iterable[_Union[J1939Signal, _Mapping]]] = ...) -> None: ...
