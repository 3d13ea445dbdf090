"""STATUSTEXT longer than its 50 characters: sent in chunks and put back together, as MAVLink 2's
extension fields `id` and `chunk_seq` provide (https://mavlink.io/en/messages/common.html#STATUSTEXT).

Chunks of one text share a non-zero `id` and count `chunk_seq` from 0. A chunk of fewer than
50 characters is the last (a text whose length is a multiple of 50 ends with an empty chunk).
`id` 0 marks a text that fits one message. MAVProxy and QGroundControl reassemble chunks the
same way, and a chunk that was lost becomes " ... " in the text.
"""

from __future__ import annotations

from wpt_service.wire.codec import Message, mavlink

TEXT_BYTES = 50  # STATUSTEXT.text, char[50]
MAX_CHUNKS = 256  # chunk_seq is a uint8
MAX_PENDING = 8  # texts being put together per sender; the oldest is dropped beyond


def statustext_chunks(text: str, severity: int, text_id: int) -> list[Message]:
    """`text` as STATUSTEXTs: one (id 0) if it fits, else chunks with id `text_id` (1-65535).
    Non-ASCII characters become '?' (the field is char)."""
    data = text.encode("ascii", "replace")
    if len(data) <= TEXT_BYTES:
        return [mavlink.MAVLink_statustext_message(severity, data, 0, 0)]
    if not 0 < text_id < 65536:
        raise ValueError(f"a chunked STATUSTEXT needs an id of 1 to 65535, not {text_id}")
    parts = [data[i : i + TEXT_BYTES] for i in range(0, len(data), TEXT_BYTES)]
    if len(parts[-1]) == TEXT_BYTES:
        parts.append(b"")  # the short chunk that says the text ended
    parts = parts[:MAX_CHUNKS]
    return [
        mavlink.MAVLink_statustext_message(severity, part, text_id, k)
        for k, part in enumerate(parts)
    ]


def _text(msg: Message) -> str:
    raw = msg.text
    return raw.decode("ascii", "replace") if isinstance(raw, bytes) else str(raw)


class StatusTexts:
    """Puts chunked STATUSTEXTs back together, per sender and id. `feed` returns a whole text
    when its last chunk arrives (or at once for an unchunked one), else None."""

    def __init__(self) -> None:
        self._pending: dict[tuple[int, int, int], dict[int, str]] = {}

    def feed(self, msg: Message) -> str | None:
        text = _text(msg)
        text_id = getattr(msg, "id", 0)
        if text_id == 0:
            return text
        key = (msg.get_srcSystem(), msg.get_srcComponent(), text_id)
        chunks = self._pending.setdefault(key, {})
        chunks[msg.chunk_seq] = text
        if len(text) == TEXT_BYTES and msg.chunk_seq < MAX_CHUNKS - 1:
            while len(self._pending) > MAX_PENDING:
                del self._pending[next(iter(self._pending))]
            return None
        del self._pending[key]
        out, expected = "", 0
        for seq in sorted(chunks):
            if seq != expected:
                out += " ... "  # a chunk lost on the way
            out += chunks[seq]
            expected = seq + 1
        return out
