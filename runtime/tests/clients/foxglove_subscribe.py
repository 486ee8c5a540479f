#!/usr/bin/env python3
"""A Foxglove WebSocket client (foxglove.websocket.v1) for the integration tests.

usage: foxglove_subscribe.py ws://HOST:PORT TOPICS SECONDS COUNT

Connects offering the foxglove.websocket.v1 subprotocol, waits for the
advertisement of every topic in TOPICS (comma-separated, e.g. /state), subscribes
to them, and collects their messages for SECONDS seconds (counted from the
start) or until COUNT messages arrived. Prints one JSON object on stdout:

    {"server": <serverInfo name>, "topics": [every advertised topic],
     "messages": [{"topic", "log_time_ns", "payload": <the message, parsed>}]}

Exits 1, saying why on stderr, when the server breaks the protocol (or cannot
be reached, or does not advertise a topic in time); 2 on wrong arguments.
Needs the `websockets` package (runtime/tests/python-requirements.txt).
"""

import json
import struct
import sys
import time

try:
    from websockets.exceptions import ConnectionClosed, WebSocketException
    from websockets.sync.client import connect
except ImportError as e:
    sys.exit(f"foxglove_subscribe.py needs the websockets package (runtime/tests/python-requirements.txt): {e}")

SUBPROTOCOL = "foxglove.websocket.v1"
MESSAGE_DATA = 0x01
# opcode, u32 LE subscription id, u64 LE log time (ns), then the payload.
MESSAGE_DATA_HEADER = struct.Struct("<BIQ")
SERVER_OPS = {"advertise", "unadvertise", "status", "removeStatus"}


class Violation(Exception):
    """The server did something foxglove.websocket.v1 does not allow (or this client does not expect)."""


def parse_json(text, what):
    try:
        return json.loads(text)
    except ValueError as e:
        raise Violation(f"{what} is not JSON ({e}): {text[:200]!r}") from None


class Session:
    def __init__(self, ws, deadline):
        self.ws = ws
        self.deadline = deadline
        self.channels = {}  # channel id -> topic
        self.topics = []  # every advertised topic, in order
        self.subscriptions = {}  # subscription id -> topic

    def recv(self):
        """The next message, or None once the deadline has passed."""
        remaining = self.deadline - time.monotonic()
        if remaining <= 0:
            return None
        try:
            return self.ws.recv(timeout=remaining)
        except TimeoutError:
            return None
        except ConnectionClosed as e:
            raise Violation(f"the server closed the connection: {e}") from None

    def server_info(self):
        message = self.recv()
        if message is None:
            raise Violation("no serverInfo before the deadline")
        if not isinstance(message, str):
            raise Violation("the first message is binary, not serverInfo")
        info = parse_json(message, "the first message")
        if not isinstance(info, dict) or info.get("op") != "serverInfo":
            raise Violation(f"the first message is not serverInfo: {message[:200]!r}")
        for field, kind in (("name", str), ("capabilities", list)):
            if not isinstance(info.get(field), kind):
                raise Violation(f"serverInfo has no {field} ({kind.__name__}): {message[:200]!r}")
        return info["name"]

    def text(self, message):
        """Takes a JSON message from the server."""
        body = parse_json(message, "a text message")
        op = body.get("op") if isinstance(body, dict) else None
        if op not in SERVER_OPS:
            raise Violation(f"unexpected message (op {op!r}): {message[:200]!r}")
        if op == "advertise":
            channels = body.get("channels")
            if not isinstance(channels, list):
                raise Violation(f"advertise without channels: {message[:200]!r}")
            for channel in channels:
                for field, kind in (("id", int), ("topic", str), ("encoding", str), ("schemaName", str),
                                    ("schema", str)):
                    if not isinstance(channel.get(field) if isinstance(channel, dict) else None, kind):
                        raise Violation(f"an advertised channel has no {field} ({kind.__name__}): {channel!r}")
                self.channels[channel["id"]] = channel["topic"]
                if channel["topic"] not in self.topics:
                    self.topics.append(channel["topic"])
        elif op == "unadvertise":
            for channel_id in body.get("channelIds", []):
                self.channels.pop(channel_id, None)
        elif op == "status":
            print(f"server status (level {body.get('level')}): {body.get('message')}", file=sys.stderr)
            if body.get("level") == 2:
                raise Violation(f"the server reports an error: {body.get('message')}")

    def binary(self, message):
        """A messageData frame, as {topic, log_time_ns, payload}."""
        if len(message) < MESSAGE_DATA_HEADER.size:
            raise Violation(f"a binary message of {len(message)} bytes, shorter than messageData's header")
        opcode, subscription, log_time_ns = MESSAGE_DATA_HEADER.unpack_from(message)
        if opcode != MESSAGE_DATA:
            raise Violation(f"a binary message with opcode {opcode:#04x}, not messageData (0x01)")
        if subscription not in self.subscriptions:
            raise Violation(f"messageData for subscription {subscription}, which this client never made")
        payload = message[MESSAGE_DATA_HEADER.size:]
        try:
            text = payload.decode("utf-8")
        except UnicodeDecodeError as e:
            raise Violation(f"a JSON message that is not UTF-8 ({e})") from None
        topic = self.subscriptions[subscription]
        return {"topic": topic, "log_time_ns": log_time_ns, "payload": parse_json(text, f"a message of {topic}")}


def run(uri, wanted, seconds, count):
    deadline = time.monotonic() + seconds
    with connect(uri, subprotocols=[SUBPROTOCOL], compression=None, open_timeout=seconds, max_size=None) as ws:
        if ws.subprotocol != SUBPROTOCOL:
            raise Violation(f"the server chose the subprotocol {ws.subprotocol!r}, not {SUBPROTOCOL}")
        session = Session(ws, deadline)
        server = session.server_info()
        while not all(topic in session.channels.values() for topic in wanted):
            message = session.recv()
            if message is None:
                missing = [t for t in wanted if t not in session.channels.values()]
                raise Violation(f"not advertised within {seconds} s: {', '.join(missing)}")
            if not isinstance(message, str):
                raise Violation("a binary message before any subscription")
            session.text(message)
        requests = []
        for subscription, topic in enumerate(wanted):
            channel_id = next(i for i, t in session.channels.items() if t == topic)
            session.subscriptions[subscription] = topic
            requests.append({"id": subscription, "channelId": channel_id})
        ws.send(json.dumps({"op": "subscribe", "subscriptions": requests}))
        messages = []
        while len(messages) < count:
            message = session.recv()
            if message is None:
                break
            if isinstance(message, str):
                session.text(message)
            else:
                messages.append(session.binary(message))
        return {"server": server, "topics": session.topics, "messages": messages}


def main(argv):
    if len(argv) != 5:
        print(__doc__.split("\n\n")[1], file=sys.stderr)
        return 2
    uri = argv[1] if "://" in argv[1] else f"ws://{argv[1]}"
    wanted = [topic for topic in argv[2].split(",") if topic]
    try:
        seconds, count = float(argv[3]), int(argv[4])
    except ValueError as e:
        print(f"foxglove_subscribe.py: SECONDS must be a number and COUNT a whole number: {e}", file=sys.stderr)
        return 2
    try:
        report = run(uri, wanted, seconds, count)
    except Violation as e:
        print(f"foxglove_subscribe.py: {uri}: {e}", file=sys.stderr)
        return 1
    except (OSError, WebSocketException) as e:
        print(f"foxglove_subscribe.py: cannot talk to {uri}: {e}", file=sys.stderr)
        return 1
    json.dump(report, sys.stdout)
    print()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
