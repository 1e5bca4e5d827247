"""Message decoders built from the definitions a log embeds, or a distro's default store.

Each channel gets its own small rosbags type store, so that a definition one channel
gets wrong (or one rosbags cannot parse, e.g. a service event) costs that channel only.
Types an embedded definition refers to but does not define (the legacy
``roslib/Header`` case of old ROS 1 bags) are taken from the default store.
"""

from __future__ import annotations

import json
import re
from collections.abc import Callable
from functools import lru_cache
from types import SimpleNamespace
from typing import Any

from rosbags.typesys import Stores, get_typestore, get_types_from_idl, get_types_from_msg
from rosbags.typesys.store import Typestore

Decoder = Callable[[bytes | memoryview], object]

_IDL_SEP = "=" * 80


class DecoderUnavailable(Exception):
    """No decoder could be built; the message says why (internal to ingest)."""


@lru_cache(maxsize=8)
def default_store(name: str) -> Typestore:
    """The builtin rosbags store ``name`` (a :class:`Stores` value, e.g. 'ros2_humble')."""
    return get_typestore(Stores(name))


def store_for_distro(distro: str | None, ros1: bool) -> str:
    """Default store name for a ROS distro string ('' or None: the latest LTS)."""
    if ros1:
        return "ros1_noetic"
    names = {s.value for s in Stores}
    key = f"ros2_{(distro or '').strip().lower()}"
    return key if key in names else "ros2_humble"


_SRV_EVENT = re.compile(r"^([^/]+)/srv/(.+)_Event$")


def internal_name(msgtype: str) -> str:
    """The name a type is registered under: service events 'pkg/srv/X_Event' become
    'pkg/msg/X_Event' (rosbags' msg parser only knows msg paths; the wire format is the same)."""
    m = _SRV_EVENT.match(msgtype)
    return f"{m.group(1)}/msg/{m.group(2)}_Event" if m else msgtype


def _srv_event_types(msgtype: str, text: str) -> dict[str, Any]:
    """Types of a service event (rosbag2 stores the .srv text for ``pkg/srv/X_Event``)."""
    m = _SRV_EVENT.match(msgtype)
    assert m is not None  # callers check the pattern
    pkg, name = m.group(1), m.group(2)
    parts = re.split(r"^---\s*$", text, maxsplit=1, flags=re.M)
    request, response = parts[0], parts[1] if len(parts) > 1 else ""
    typs = dict(get_types_from_msg(request, f"{pkg}/msg/{name}_Request"))
    typs.update(get_types_from_msg(response, f"{pkg}/msg/{name}_Response"))
    typs.update(get_types_from_msg(
        f"service_msgs/ServiceEventInfo info\n{pkg}/{name}_Request[<=1] request\n"
        f"{pkg}/{name}_Response[<=1] response\n", f"{pkg}/msg/{name}_Event"))
    return typs


def _parse(msgtype: str, schema_encoding: str, text: str) -> dict[str, Any]:
    if _SRV_EVENT.match(msgtype) and schema_encoding in ("ros2msg", "msg", "") and "MSG:" not in text:
        return _srv_event_types(msgtype, text)
    if schema_encoding in ("ros2msg", "ros1msg", "msg"):
        return dict(get_types_from_msg(text, msgtype))
    if schema_encoding in ("ros2idl", "idl"):
        typs: dict[str, Any] = {}
        if text.startswith(f"{_IDL_SEP}\nIDL: "):
            for part in text.split(_IDL_SEP)[1:]:
                _, idl = part.strip("\n").split("\n", 1)
                typs.update(get_types_from_idl(idl))
        else:
            typs.update(get_types_from_idl(text))
        return typs
    raise DecoderUnavailable(f"schema encoding {schema_encoding!r} is not supported")


def _complete(store: Typestore, msgtype: str, default_name: str) -> None:
    """Pull types referenced but not defined from the default store ``default_name`` until
    ``msgtype`` resolves.

    Types newer than the default distro (``service_msgs`` came with Iron) are taken from
    the latest store. Either store is loaded only when a type is missing (a log that embeds
    whole definitions, as every MCAP the twin writes does, never imports them).
    """
    for _ in range(64):
        try:
            store.get_msgdef(msgtype)
            return
        except KeyError as err:
            missing = str(err.args[0]) if err.args else ""
            default = default_store(default_name)
            source = default if missing in default.fielddefs else default_store("ros2_jazzy")
            if missing not in source.fielddefs or missing in store.fielddefs:
                raise DecoderUnavailable(
                    f"type {missing!r} is neither defined in the file nor in the default store"
                ) from err
            store.register({missing: source.fielddefs[missing]})
    raise DecoderUnavailable(f"could not resolve the dependencies of {msgtype!r}")


def build_store(
    msgtype: str, schema_encoding: str, schema_text: str, default_name: str
) -> tuple[Typestore, list[str]]:
    """A type store that knows ``msgtype``; returns it and notes on where types came from.

    A store built from an embedded definition is shared by every channel (of this log or a
    later one in the process) with the same type, encoding and text: parsing the text and
    generating the types' classes and (de)serialisers is most of a log's set-up (a COBRA log's
    14 channels have 8 distinct definitions). A definition one channel gets wrong still costs
    only the channels that embed that same text.

    Raises
    ------
    DecoderUnavailable
        Neither the embedded definition nor the default store describes ``msgtype``.
    """
    notes: list[str] = []
    if schema_text.strip():
        try:
            return _embedded_store(msgtype, schema_encoding, schema_text, default_name), notes
        except DecoderUnavailable as err:
            notes.append(f"embedded definition of {msgtype} unusable ({err})")
        except Exception as err:  # rosbags raises many types on bad text
            first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
            notes.append(f"embedded definition of {msgtype} unparsable ({first[:120]})")
    default = default_store(default_name)
    if msgtype in default.fielddefs:
        notes.append(f"{msgtype} decoded with the {default_name} default type store")
        return default, notes
    reason = "; ".join(notes) if notes else "no definition embedded in the file"
    raise DecoderUnavailable(f"unknown type {msgtype}: {reason}, and not in the {default_name} store")


@lru_cache(maxsize=64)
def _embedded_store(msgtype: str, schema_encoding: str, schema_text: str, default_name: str) -> Typestore:
    """The store of one embedded definition (see :func:`build_store`; raises what it catches)."""
    typs = _parse(msgtype, schema_encoding, schema_text)
    store = get_typestore(Stores.EMPTY)
    store.register(typs)
    _complete(store, internal_name(msgtype), default_name)
    return store


def make_decoder(
    msgtype: str, message_encoding: str, schema_encoding: str, schema_text: str, default_name: str
) -> tuple[Decoder, list[str]]:
    """A bytes -> message callable for one channel, plus provenance notes.

    ``message_encoding``: 'cdr', 'ros1' or 'json'. JSON messages become nested
    :class:`types.SimpleNamespace` objects with the same attribute names as the ROS type.
    """
    if message_encoding == "json":
        return _json_decode, []
    if message_encoding not in ("cdr", "ros1"):
        raise DecoderUnavailable(
            f"message encoding {message_encoding!r} is not supported (cdr, ros1 or json expected)"
        )
    store, notes = build_store(msgtype, schema_encoding, schema_text, default_name)
    msgtype = internal_name(msgtype) if internal_name(msgtype) in store.fielddefs else msgtype
    store.get_msgdef(msgtype)  # generate now, not inside the per-message loop
    return RosbagsDecoder(store, msgtype, message_encoding), notes


class RosbagsDecoder:
    """bytes -> message of one type through a rosbags store; ``store`` and ``typename`` are
    kept for the column-wise decoder (:mod:`cobra_twin.ingest.batch`), which walks the same
    definition."""

    def __init__(self, store: Typestore, typename: str, encoding: str) -> None:
        self.store, self.typename, self.encoding = store, typename, encoding
        self._deser = store.deserialize_cdr if encoding == "cdr" else store.deserialize_ros1

    def __call__(self, raw: bytes | memoryview) -> object:
        return self._deser(raw, self.typename)


def _ns(obj: Any) -> Any:
    if isinstance(obj, dict):
        return SimpleNamespace(**{k: _ns(v) for k, v in obj.items()})
    if isinstance(obj, list):
        return [_ns(v) for v in obj]
    return obj


def _json_decode(raw: bytes | memoryview) -> object:
    return _ns(json.loads(bytes(raw)))
