"""Channel decoders from the definitions a log embeds, including the empty definition.

A message type with no fields (a trigger, a heartbeat) has an empty ``ros2msg`` /
``ros1msg`` definition. The type stores read empty text as "no definition embedded"
and look the type up in a distro's store, which a custom type is not in; here an empty
definition the file does record is taken at its word: a type with no fields.
"""

from __future__ import annotations

from rosbags.typesys import Stores, get_typestore

from cobra_twin.ingest.typestores import Decoder, DecoderUnavailable, internal_name, make_decoder

#: Schema encodings whose empty text means "no fields" (rosbag2 writes 'unknown' when it
#: could not find a definition, never an empty 'ros2msg').
MSG_ENCODINGS = ("ros2msg", "ros1msg", "msg")
# CDR of a type with no fields: 4-byte encapsulation header, rosidl's one placeholder
# uint8 member, up to 3 bytes of padding; some writers leave out the member
_CDR_MAX = 8


def channel_decoder(
    msgtype: str, message_encoding: str, schema_encoding: str, schema_text: str,
    default_name: str, *, defined: bool,
) -> tuple[Decoder, list[str]]:
    """:func:`~cobra_twin.ingest.typestores.make_decoder`, plus types with no fields.

    ``defined`` says the file records a definition for the type (an MCAP schema, a
    rosbag2 message_definitions row, a ROS 1 connection's message_definition), even if
    its text is empty. A type the default store knows is decoded with that store's
    fields, since some writers record empty text for every type.

    Raises
    ------
    DecoderUnavailable
        No decoder can be built (the reason is in the message).
    """
    try:
        return make_decoder(msgtype, message_encoding, schema_encoding, schema_text, default_name)
    except DecoderUnavailable:
        if not (defined and not schema_text.strip() and schema_encoding in MSG_ENCODINGS
                and message_encoding in ("cdr", "ros1")):
            raise
    return empty_decoder(msgtype, message_encoding), [
        f"{msgtype}: empty definition, decoded as a message type with no fields"]


def empty_decoder(msgtype: str, message_encoding: str) -> Decoder:
    """Decoder of a type with no fields; a payload with content fails (the definition was
    missing, not empty).

    Raises
    ------
    DecoderUnavailable
        ``msgtype`` is no valid type name (``pkg/msg/Name``).
    """
    name = internal_name(msgtype)
    store = get_typestore(Stores.EMPTY)
    try:
        store.register({name: ([], [])})
        store.get_msgdef(name)
    except Exception as err:  # rosbags raises several types on a bad name
        raise DecoderUnavailable(f"type name {msgtype!r} unusable ({err})") from err
    if message_encoding == "ros1":
        def decode_ros1(raw: bytes | memoryview) -> object:
            return store.deserialize_ros1(raw, name)  # checks the payload is empty

        return decode_ros1

    def decode_cdr(raw: bytes | memoryview) -> object:
        if not 4 <= len(raw) <= _CDR_MAX:
            raise ValueError(f"{len(raw)} bytes for {msgtype}, whose definition is empty")
        return store.deserialize_cdr(bytes(raw) if len(raw) > 4 else bytes(raw) + b"\x00", name)

    return decode_cdr
