"""Foxglove's map for recordings made before ``gnss/location`` existed: a
copy of the file with every GNSS fix (``gnss/data``) also as
``foxglove.LocationFix`` on ``tlog/<t>/gnss/location``, the rest copied as
it is (schemas, channels, messages, metadata, attachments). A file that has
the channel already is copied without a second one."""

from __future__ import annotations

import os
from dataclasses import dataclass

from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

import schemas
from schemas import foxglove, pb


@dataclass
class LocationCopy:
    messages: int = 0  #: copied as they were
    added: int = 0  #: LocationFix messages added
    without_position: int = 0  #: fixes with no position (not drawn; still on gnss/data)
    undecodable: int = 0  #: gnss/data messages that did not decode: counted, left out of the map
    had_location: bool = False


def with_location(src: str | os.PathLike[str], dst: str | os.PathLike[str]) -> LocationCopy:
    """Copy ``src`` to ``dst`` adding LocationFix where the file has none."""
    rep = LocationCopy()
    with open(src, "rb") as fi:
        reader = make_reader(fi)
        summary = reader.get_summary()
        channels = summary.channels if summary is not None else {}
        rep.had_location = any(c.topic.endswith("/gnss/location") for c in channels.values())
        with open(dst, "wb") as fo:
            w = Writer(fo, compression=CompressionType.ZSTD)
            header = reader.get_header()
            w.start(profile=header.profile, library=header.library)
            schema_ids: dict[int, int] = {}
            channel_ids: dict[int, int] = {}
            loc_channels: dict[str, int] = {}
            loc_schema = 0
            for sch, ch, m in reader.iter_messages(log_time_order=True):
                if ch.id not in channel_ids:
                    sid = 0
                    if sch is not None:
                        if sch.id not in schema_ids:
                            schema_ids[sch.id] = w.register_schema(sch.name, sch.encoding, sch.data)
                        sid = schema_ids[sch.id]
                    channel_ids[ch.id] = w.register_channel(ch.topic, ch.message_encoding, sid, dict(ch.metadata))
                w.add_message(channel_ids[ch.id], m.log_time, m.data, m.publish_time, m.sequence)
                rep.messages += 1
                if rep.had_location or not ch.topic.endswith("/gnss/data"):
                    continue
                try:
                    fix = schemas.decode(pb.GnssFix, m.data)
                except schemas.DecodeError:
                    rep.undecodable += 1
                    continue
                data = foxglove.location_fix(fix)
                if data is None:
                    rep.without_position += 1
                    continue
                topic = ch.topic[: -len("data")] + "location"
                if topic not in loc_channels:
                    if not loc_schema:
                        loc_schema = w.register_schema(
                            foxglove.LOCATION_FIX, foxglove.JSON_SCHEMA, foxglove.location_fix_schema()
                        )
                    loc_channels[topic] = w.register_channel(topic, "json", loc_schema)
                w.add_message(loc_channels[topic], m.log_time, data, fix.header.t0_ns, rep.added)
                rep.added += 1
            for md in reader.iter_metadata():
                w.add_metadata(md.name, dict(md.metadata))
            for a in reader.iter_attachments():
                w.add_attachment(a.create_time, a.log_time, a.name, a.media_type, a.data)
            w.finish()
    return rep
