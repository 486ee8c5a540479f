#!/usr/bin/env python3
"""The Zenoh client of the integration tests: drives `eima serve` over Zenoh
with the official Python binding (eclipse-zenoh==1.10.2, `import zenoh`), as
another program would.

    zenoh_client.py ENDPOINT ROBOT CMD [JSON]
        Sends the query eima/ROBOT/CMD with JSON (default: none, i.e. {}) as
        its payload and prints the reply's JSON on one line. Exit 0 if a reply
        came (whatever its "ok"), 1 if none did.

    zenoh_client.py ENDPOINT ROBOT --events SECONDS [--until-outcomes N]
        Subscribes to eima/ROBOT/events and prints every event as one JSON
        line, until N events with "event": "outcome" arrived (exit 0) or
        SECONDS are up (exit 0 without --until-outcomes, else 1). Once the
        subscription is declared and the server answered a status query it
        writes "zenoh_client: subscribed" to stderr: wait for that line before
        making the server publish.

    zenoh_client.py ENDPOINT[,ENDPOINT...] --robots A,B CMD [JSON] [--outcomes SECONDS]
        One client driving several servers: subscribes to each robot's
        events, sends CMD (with JSON) to each robot and prints
        {"robot": R, "reply": {...}} per reply, then with --outcomes prints
        {"robot": R, "event": {...}} per event until every robot reported an
        outcome or SECONDS are up. With one endpoint every robot is reached
        through it; with as many endpoints as robots, robot i through
        endpoint i (one session each). Exit 0 if every reply came with
        "ok": true and (with --outcomes) every outcome arrived, else 1.

ENDPOINT is a zenoh locator, e.g. tcp/127.0.0.1:7447 or unixsock-stream/PATH.
Each session is a zenoh client connecting to its endpoint only (multicast
scouting off), so a test reaches exactly the server it started. Usage errors
exit 2.
"""

import argparse
import json
import queue
import sys
import time

import zenoh

QUERY_TIMEOUT_S = 10.0


def open_session(endpoint):
    """A client session connected to `endpoint` alone."""
    config = zenoh.Config()
    config.insert_json5("mode", json.dumps("client"))
    config.insert_json5("connect/endpoints", json.dumps([endpoint]))
    config.insert_json5("scouting/multicast/enabled", "false")
    return zenoh.open(config)


def query(session, robot, cmd, payload):
    """The JSON reply to eima/ROBOT/CMD, or None if no server answered."""
    key = f"eima/{robot}/{cmd}"
    replies = session.get(key, payload=payload, encoding="application/json", timeout=QUERY_TIMEOUT_S)
    for reply in replies:
        if reply.ok is not None:
            return json.loads(reply.ok.payload.to_string())
        return {"ok": False, "error": f"zenoh error reply on {key}: {reply.err.payload.to_string()}"}
    return None


def subscribe(session, robot, events):
    """Declares a subscriber on eima/ROBOT/events putting (robot, event) into `events`."""

    def on_sample(sample):
        try:
            event = json.loads(sample.payload.to_string())
        except ValueError as e:
            event = {"event": "unreadable", "error": str(e)}
        events.put((robot, event))

    return session.declare_subscriber(f"eima/{robot}/events", on_sample)


def print_line(value):
    print(json.dumps(value, separators=(",", ":")), flush=True)


def is_outcome(event):
    return isinstance(event, dict) and event.get("event") == "outcome"


def events_within(events, seconds):
    """The (robot, event) pairs that arrive in `events` within `seconds`."""
    deadline = time.monotonic() + seconds
    while (left := deadline - time.monotonic()) > 0:
        try:
            yield events.get(timeout=left)
        except queue.Empty:
            return


def one_request(endpoint, robot, cmd, payload):
    with open_session(endpoint) as session:
        reply = query(session, robot, cmd, payload)
    if reply is None:
        print(f"zenoh_client: no reply on eima/{robot}/{cmd} from {endpoint}", file=sys.stderr)
        return 1
    print_line(reply)
    return 0


def watch_events(endpoint, robot, seconds, until_outcomes):
    events = queue.Queue()
    with open_session(endpoint) as session:
        subscriber = subscribe(session, robot, events)
        # A round trip, so that the server has seen the subscription too.
        if query(session, robot, "status", None) is None:
            print(f"zenoh_client: no reply on eima/{robot}/status from {endpoint}", file=sys.stderr)
            return 1
        print("zenoh_client: subscribed", file=sys.stderr, flush=True)
        outcomes = 0
        if until_outcomes is None or until_outcomes > 0:
            for _, event in events_within(events, seconds):
                print_line(event)
                outcomes += is_outcome(event)
                if until_outcomes is not None and outcomes >= until_outcomes:
                    break
        subscriber.undeclare()
    if until_outcomes is not None and outcomes < until_outcomes:
        print(f"zenoh_client: {outcomes} of {until_outcomes} outcomes within {seconds} s", file=sys.stderr)
        return 1
    return 0


def drive_robots(endpoints, robots, cmd, payload, seconds):
    if len(endpoints) not in (1, len(robots)):
        print("zenoh_client: give one endpoint, or one per robot", file=sys.stderr)
        return 2
    sessions = [open_session(endpoint) for endpoint in endpoints]
    session_of = {robot: sessions[i if len(sessions) > 1 else 0] for i, robot in enumerate(robots)}
    events = queue.Queue()
    try:
        subscribers = [subscribe(session_of[robot], robot, events) for robot in robots]
        if seconds is not None:
            for robot in robots:
                query(session_of[robot], robot, "status", None)
        status = 0
        for robot in robots:
            reply = query(session_of[robot], robot, cmd, payload)
            if reply is None:
                reply = {"ok": False, "error": f"no reply on eima/{robot}/{cmd}"}
            print_line({"robot": robot, "reply": reply})
            if reply.get("ok") is not True:
                status = 1
        if seconds is not None:
            waiting = set(robots)
            if waiting:
                for robot, event in events_within(events, seconds):
                    print_line({"robot": robot, "event": event})
                    if is_outcome(event):
                        waiting.discard(robot)
                    if not waiting:
                        break
            if waiting:
                print(f"zenoh_client: no outcome within {seconds} s from {sorted(waiting)}", file=sys.stderr)
                status = 1
        for subscriber in subscribers:
            subscriber.undeclare()
        return status
    finally:
        for session in sessions:
            session.close()


def main(argv):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("endpoint", help="zenoh locator(s), comma-separated with --robots")
    parser.add_argument("rest", nargs="*", help="ROBOT CMD [JSON], CMD [JSON] with --robots, or ROBOT with --events")
    parser.add_argument("--events", type=float, metavar="SECONDS", help="print eima/ROBOT/events for SECONDS")
    parser.add_argument("--until-outcomes", type=int, metavar="N", help="with --events: stop after N outcomes")
    parser.add_argument("--robots", metavar="A,B", help="send CMD to each of these robots")
    parser.add_argument("--outcomes", type=float, metavar="SECONDS", help="with --robots: wait for every outcome")
    args = parser.parse_intermixed_args(argv)

    def payload_of(text):
        if text is None:
            return None
        try:
            json.loads(text)
        except ValueError as e:
            # Sent as it is all the same: the server's answer to it is what a test may want.
            print(f"zenoh_client: warning: the payload is not JSON: {e}", file=sys.stderr)
        return text

    if args.robots is not None:
        if not 1 <= len(args.rest) <= 2 or args.events is not None:
            parser.error("--robots takes CMD [JSON]")
        robots = [robot for robot in args.robots.split(",") if robot]
        endpoints = args.endpoint.split(",")
        payload = payload_of(args.rest[1] if len(args.rest) == 2 else None)
        return drive_robots(endpoints, robots, args.rest[0], payload, args.outcomes)
    if args.events is not None:
        if len(args.rest) != 1:
            parser.error("--events takes ROBOT")
        return watch_events(args.endpoint, args.rest[0], args.events, args.until_outcomes)
    if not 2 <= len(args.rest) <= 3:
        parser.error("expected ROBOT CMD [JSON]")
    payload = payload_of(args.rest[2] if len(args.rest) == 3 else None)
    return one_request(args.endpoint, args.rest[0], args.rest[1], payload)


if __name__ == "__main__":
    try:
        sys.exit(main(sys.argv[1:]))
    except zenoh.ZError as e:
        # E.g. no server listening on the endpoint: one line, not a traceback.
        print(f"zenoh_client: {e}", file=sys.stderr)
        sys.exit(1)
