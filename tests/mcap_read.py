"""Read an offcut MCAP log back with ``mcap``'s reader and decoders independent of the writer:
protobuf messages through ``mcap-protobuf-support`` (from the schemas in the file), JSON ones through
``json``. Each message as ``(topic, schema name, log time ns, message)``: a dict for JSON and flat
protobuf messages (every field, defaults included), the decoded protobuf object for nested ones
(``as_dict`` converts one)."""

from __future__ import annotations

import json

import pytest
from mcap.decoder import DecoderFactory
from mcap.reader import make_reader

protobuf_decoder = pytest.importorskip("mcap_protobuf.decoder")
from google.protobuf.json_format import MessageToDict  # noqa: E402


class JsonDecoder(DecoderFactory):
    def decoder_for(self, message_encoding, schema):
        return json.loads if message_encoding == "json" else None


def as_dict(message) -> dict:
    return MessageToDict(message, preserving_proto_field_name=True,
                         always_print_fields_with_no_presence=True)


def _flat(message) -> "dict | None":
    fields = message.DESCRIPTOR.fields
    if any(f.message_type is not None for f in fields):
        return None
    return {f.name: getattr(message, f.name) for f in fields}


def read_log(path, **options):
    """(summary, [(topic, schema name, log_time_ns, message)]); ``options`` go to
    ``iter_decoded_messages`` (``topics``, ``log_time_order``)."""
    with open(path, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[protobuf_decoder.DecoderFactory(),
                                                    JsonDecoder()])
        summary = reader.get_summary()
        out = []
        for schema, channel, message, decoded in reader.iter_decoded_messages(**options):
            if not isinstance(decoded, dict):
                decoded = _flat(decoded) or decoded
            out.append((channel.topic, schema.name, message.log_time, decoded))
    return summary, out
