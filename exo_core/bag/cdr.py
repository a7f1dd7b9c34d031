"""CDR (de)serialization of messages from their definitions (``mcap_ros2``).
"""

from __future__ import annotations

import contextlib
import io
from functools import lru_cache
from typing import Any

from exo_core.bag.errors import CorruptBagError
from exo_core.bag.msgdefs import MessageDefinition, message_definition
from exo_core.bag.services import decodable
from exo_core.common.errors import ExoError

# ----------------------------------------------------------------------------------- CDR helpers


@lru_cache(maxsize=256)
def _encoders(name: str, text: str) -> dict[str, Any]:
    from mcap_ros2._dynamic import serialize_dynamic

    sink = io.StringIO()
    with contextlib.redirect_stdout(sink), contextlib.redirect_stderr(sink):
        return serialize_dynamic(name, text)


@lru_cache(maxsize=512)
def _decoders(name: str, text: str) -> dict[str, Any]:
    from mcap_ros2._dynamic import generate_dynamic

    sink = io.StringIO()  # its vendored parser prints errors before raising them
    with contextlib.redirect_stdout(sink), contextlib.redirect_stderr(sink):
        return generate_dynamic(name, text)


def serialize(type_name: str, value: Any, *, definition: MessageDefinition | None = None) -> bytes:
    """CDR bytes of ``value`` (a mapping or an object with the fields) as message ``type_name``.

    Missing fields take their defaults; uses ``mcap_ros2``'s encoder built from the schema
    text (of ``definition``, or of :func:`~exo_core.bag.msgdefs.message_definition`).
    """
    d = definition if definition is not None else message_definition(type_name)
    try:
        enc = _encoders(d.name, d.text)[d.name]
        return bytes(enc(value))
    except ExoError:
        raise
    except Exception as exc:  # mcap_ros2 raises assorted errors for bad values
        raise ExoError(f"cannot serialize a {d.name} from {value!r:.100}: {exc!r}") from None


def deserialize(type_name: str, data: bytes, *, definition: MessageDefinition | None = None) -> Any:
    """Decode CDR ``data`` as ``type_name`` with ``mcap_ros2`` (an object with the fields)."""
    d = definition if definition is not None else message_definition(type_name)
    return _decode(d.name, d.text, data, where=d.name)


def _decode(name: str, text: str, data: bytes, *, where: str) -> Any:
    try:
        dname, dtext = decodable(name, text)  # a service event's .srv schema: the event's definition
        dec = _decoders(dname, dtext)[dname]
    except Exception as exc:
        raise CorruptBagError(f"{where}: schema {name} does not parse as ros2msg: {exc!r}") from None
    try:
        return dec(data)
    except Exception as exc:
        raise CorruptBagError(f"{where}: message does not decode as {name}: {exc!r}") from None
