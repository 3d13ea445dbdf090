"""The referee of every MCAP a test writes: read by the MCAP project's own reader, protobuf
channels decoded by its protobuf decoder (mcap-protobuf-support) from the schema in the file,
JSON channels parsed and checked against the JSON schema in the file (jsonschema). Nothing
of wpt decodes here."""

from __future__ import annotations

import json
from collections import Counter, defaultdict
from collections.abc import Callable
from pathlib import Path
from typing import Any

import jsonschema
from mcap.decoder import DecoderFactory as McapDecoderFactory
from mcap.reader import make_reader
from mcap.records import Schema
from mcap_protobuf.decoder import DecoderFactory as ProtobufDecoderFactory


class JsonSchemaDecoderFactory(McapDecoderFactory):
    """JSON messages, each validated against its channel's JSON schema (one must be there)."""

    def decoder_for(
        self, message_encoding: str, schema: Schema | None
    ) -> Callable[[bytes], Any] | None:
        if message_encoding != "json":
            return None
        assert schema is not None and schema.encoding == "jsonschema", schema
        doc = json.loads(schema.data)
        jsonschema.Draft202012Validator.check_schema(doc)
        validator = jsonschema.Draft202012Validator(doc)

        def decode(data: bytes) -> Any:
            obj = json.loads(data)  # strict JSON: NaN would not parse as standard JSON either
            validator.validate(obj)
            return obj

        return decode


def _strict_json(data: bytes) -> None:
    def refuse(name: str) -> None:
        raise ValueError(f"not JSON: {name}")

    json.loads(data, parse_constant=refuse)


def read_mcap(path: Path) -> tuple[Counter[str], dict[str, list[tuple[int, Any]]], Any]:
    """Every message of the MCAP decoded and checked: (count by topic, the decoded messages by
    topic as (log time ns, message), the summary's statistics). Raises on any message that
    does not decode or validate."""
    counts: Counter[str] = Counter()
    messages: dict[str, list[tuple[int, Any]]] = defaultdict(list)
    with path.open("rb") as f:
        reader = make_reader(
            f, decoder_factories=[ProtobufDecoderFactory(), JsonSchemaDecoderFactory()]
        )
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            if channel.message_encoding == "json":
                _strict_json(message.data)
            else:
                assert channel.message_encoding == "protobuf", channel
                assert schema is not None and schema.name.startswith("foxglove."), schema
            counts[channel.topic] += 1
            messages[channel.topic].append((message.log_time, decoded))
        stats = reader.get_summary().statistics
    return counts, messages, stats
