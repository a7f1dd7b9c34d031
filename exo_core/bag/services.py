"""Service events as rosbag2 Jazzy records them: ``<service>/_service_event`` topics of type
``pkg/srv/Name_Event``, whose schema is the service's ``.srv`` text (request, ``---``, response, then the
``MSG:`` sections of the types it uses) with encoding ``ros2msg``.

Such a schema is not a message definition, so :func:`decodable` turns it into the one of the event message
rosidl generates (``service_msgs/ServiceEventInfo info``, ``Request[<=1] request``,
``Response[<=1] response``) for the CDR decoder; a schema that is already the event's message definition
is used as it is. :func:`count_events` counts requests and responses the way ``ros2 bag info`` does
(distinct client and sequence number)::

    is_service_event("/exo/plant/set_paused/_service_event", "std_srvs/srv/SetBool_Event")   # True
    service_of("/exo/plant/set_paused/_service_event", "std_srvs/srv/SetBool_Event")
    # ("/exo/plant/set_paused", "std_srvs/srv/SetBool")
"""

from __future__ import annotations

import re
from collections.abc import Iterable
from dataclasses import dataclass

SUFFIX = "/_service_event"
EVENT_TYPE = re.compile(r"^(?P<pkg>[A-Za-z0-9_]+)/srv/(?P<name>[A-Za-z0-9_]+)_Event$")
DELIMITER = "=" * 80 + "\n"
REQUESTS = (0, 1)  # service_msgs/msg/ServiceEventInfo: REQUEST_SENT, REQUEST_RECEIVED
RESPONSES = (2, 3)  # RESPONSE_SENT, RESPONSE_RECEIVED
#: service_msgs/msg/ServiceEventInfo and builtin_interfaces/msg/Time (ROS 2 Jazzy), fields only.
_INFO = ("MSG: service_msgs/ServiceEventInfo\nuint8 REQUEST_SENT = 0\nuint8 REQUEST_RECEIVED = 1\n"
         "uint8 RESPONSE_SENT = 2\nuint8 RESPONSE_RECEIVED = 3\nuint8 event_type\n"
         "builtin_interfaces/Time stamp\nchar[16] client_gid\nint64 sequence_number\n"
         + DELIMITER + "MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n")


@dataclass(frozen=True)
class ServiceInfo:
    """A recorded service: name, type (``pkg/srv/Name``), distinct requests and responses, and the event
    topic's serialization format (what ``ros2 bag info`` shows under "Service information")."""

    name: str
    type: str
    request_count: int
    response_count: int
    serialization_format: str = "cdr"


def is_service_event(topic: str, type_name: str) -> bool:
    """True for a service-event topic (rosbag2's rule: the name ends with ``/_service_event`` and the
    type is ``pkg/srv/Name_Event``)."""
    return topic.endswith(SUFFIX) and EVENT_TYPE.match(type_name) is not None


def service_of(topic: str, type_name: str) -> tuple[str, str]:
    """(service name, service type) of a service-event topic."""
    m = EVENT_TYPE.match(type_name)
    assert m is not None, type_name
    return topic[:-len(SUFFIX)], f"{m['pkg']}/srv/{m['name']}"


def decodable(type_name: str, text: str) -> tuple[str, str]:
    """(name, ros2msg text) to build a CDR decoder from for a schema: a service event's ``.srv`` text
    becomes the event's message definition (under names the vendored rosidl parser accepts:
    ``pkg/msg/NameEvent``, ``pkg/NameRequest``, ``pkg/NameResponse``); any other schema is returned as is."""
    m = EVENT_TYPE.match(type_name)
    if m is None:
        return type_name, text
    top, sep, deps = text.partition(DELIMITER)
    lines = top.split("\n")
    split = [i for i, line in enumerate(lines) if line.strip() == "---"]
    if not split:
        return type_name, text  # already the event's message definition
    pkg, name = m["pkg"], m["name"].replace("_", "")
    request, response = "\n".join(lines[:split[0]]), "\n".join(lines[split[0] + 1:])
    event = (f"service_msgs/ServiceEventInfo info\n{pkg}/{name}Request[<=1] request\n"
             f"{pkg}/{name}Response[<=1] response\n" + DELIMITER + _INFO
             + DELIMITER + f"MSG: {pkg}/{name}Request\n{request}\n"
             + DELIMITER + f"MSG: {pkg}/{name}Response\n{response}\n")
    return f"{pkg}/msg/{name}Event", event + (DELIMITER + deps if sep else "")


def event_key(data: bytes) -> tuple[int, bytes, int]:
    """(event_type, client_gid, sequence_number) of a service event's CDR bytes (the ServiceEventInfo
    that starts every event message: uint8, Time, char[16], int64 at its CDR offsets)."""
    if len(data) < 44:
        raise ValueError(f"a service event of {len(data)} bytes is too short")
    seq = int.from_bytes(data[36:44], "little" if data[1] & 1 else "big", signed=True)  # CDR_LE / CDR_BE
    return data[4], bytes(data[16:32]), seq


def count_events(events: Iterable[bytes]) -> tuple[int, int]:
    """(requests, responses) among a service's event messages: distinct (client, sequence number)."""
    requests: set[tuple[bytes, int]] = set()
    responses: set[tuple[bytes, int]] = set()
    for data in events:
        kind, gid, seq = event_key(data)
        if kind in REQUESTS:
            requests.add((gid, seq))
        elif kind in RESPONSES:
            responses.add((gid, seq))
    return len(requests), len(responses)
