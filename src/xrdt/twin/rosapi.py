"""rosapi's read-only services, answered by the hub as rosbridge_suite's rosapi node answers them,
so that stock clients' introspection works: roslibpy's `Ros.get_topics()`, `get_topic_type()`,
`get_services()`, `get_nodes()` and roslibjs's `getTopics` etc. (they call these services).

The answers' layout follows `rosapi_msgs/srv/*` (Topics: `topics`, `types`; TopicType: `type`;
Services: `services`; Nodes: `nodes`). The hub is one node, `/xrdt_hub`.
"""

from __future__ import annotations

from typing import Any

from xrdt.twin.protocol import SERVICES

NODE = "/xrdt_hub"


def answer(service: str, args: Any, topics: dict[str, str]) -> dict[str, Any]:
    """The `values` of a rosapi call; topics: every topic with a publisher now, by type.
    ValueError naming what is wrong (an unknown rosapi service, a bad argument)."""
    if service == "/rosapi/topics":
        names = sorted(topics)
        return {"topics": names, "types": [topics[t] for t in names]}
    if service == "/rosapi/topic_type":
        topic = (args or {}).get("topic") if isinstance(args, dict) else None
        if not isinstance(topic, str):
            raise ValueError('/rosapi/topic_type: args must be {"topic": "/name"}')
        return {"type": topics.get(topic, "")}  # rosapi answers "" for an unknown topic
    if service == "/rosapi/services":
        return {"services": sorted(SERVICES)}
    if service == "/rosapi/nodes":
        return {"nodes": [NODE]}
    offered = ", ".join(s for s in sorted(SERVICES) if s.startswith("/rosapi/"))
    raise ValueError(f"unknown rosapi service {service!r}; the hub answers {offered}")
