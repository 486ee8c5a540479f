#!/usr/bin/env python3
"""The control tick's lateness under `eima serve`, with and without watchers.

usage: serve_lateness.py EIMA [ROUNDS]

Starts `EIMA serve` on the realtime clock (the Melfa, the bottle scenario) with
the Foxglove live view and a Zenoh node, and runs the grasp-and-lift ROUNDS
times in each of two conditions, alternated (A B A B …, so that the VM's drift
falls on both alike):
  A  nobody watching;
  B  a Foxglove WebSocket client subscribed to every advertised topic, and a
     Zenoh subscriber on `eima/<robot>/**`, both reading all they get.
Each action's report gives its tick lateness (p50, p99, max); the script prints
a Markdown section: the medians of each condition, and the goal (B's p99 at most
A's + 50 µs). Needs the packages of runtime/tests/python-requirements.txt
(websockets, eclipse-zenoh) on PYTHONPATH; scripts/benchmarks.sh installs them.
"""

import json
import os
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time
import warnings

import zenoh
from websockets.sync.client import connect

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Control:
    """The server's Unix socket: JSON lines."""

    def __init__(self, path):
        self.sock = socket.socket(socket.AF_UNIX)
        self.sock.connect(path)
        self.file = self.sock.makefile("rw")

    def ask(self, **request):
        self.file.write(json.dumps(request) + "\n")
        self.file.flush()
        while "ok" not in (reply := json.loads(self.file.readline())):
            pass
        return reply

    def outcome(self, job):
        while True:
            event = json.loads(self.file.readline())
            if event.get("event") == "outcome" and event.get("id") == job:
                return event


class Watchers:
    """A Foxglove client on every topic and a Zenoh subscriber, counting."""

    def __init__(self, ws_url, zenoh_endpoint, robot):
        self.count = {"foxglove": 0, "zenoh": 0}
        self.stop = False
        self.ws = connect(ws_url, subprotocols=["foxglove.websocket.v1"], max_size=None)
        channels = {}
        deadline = time.time() + 10
        while not channels and time.time() < deadline:
            m = self.ws.recv(timeout=10)
            if isinstance(m, str) and json.loads(m).get("op") == "advertise":
                channels = {c["id"]: c["topic"] for c in json.loads(m)["channels"]}
        subs = [{"id": i, "channelId": c} for i, c in enumerate(channels)]
        self.ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
        self.thread = threading.Thread(target=self._read, daemon=True)
        self.thread.start()
        conf = zenoh.Config()
        conf.insert_json5("mode", '"peer"')
        conf.insert_json5("connect/endpoints", json.dumps([zenoh_endpoint]))
        conf.insert_json5("scouting/multicast/enabled", "false")
        self.session = zenoh.open(conf)
        self.sub = self.session.declare_subscriber(f"eima/{robot}/**", self._zenoh)

    def _zenoh(self, _sample):
        self.count["zenoh"] += 1

    def _read(self):
        while not self.stop:
            try:
                self.ws.recv(timeout=0.5)
                self.count["foxglove"] += 1
            except TimeoutError:
                continue
            except Exception:
                return

    def close(self):
        self.stop = True
        self.thread.join()
        self.ws.close()
        self.sub.undeclare()
        self.session.close()


def main():
    # (websockets would rather the connection were a context manager; it lives across calls here)
    warnings.filterwarnings("ignore", category=DeprecationWarning)
    eima = sys.argv[1]
    rounds = int(sys.argv[2]) if len(sys.argv) > 2 else 3
    robot = "melfa"
    with tempfile.TemporaryDirectory() as tmp:
        control = os.path.join(tmp, "s.sock")
        fox = f"127.0.0.1:{free_port()}"
        endpoint = f"tcp/127.0.0.1:{free_port()}"
        config = os.path.join(tmp, "zenoh.json5")
        with open(config, "w") as f:
            json.dump({"mode": "peer", "listen": {"endpoints": [endpoint]}, "scouting": {"multicast": {"enabled": False}}}, f)
        server = subprocess.Popen(
            [eima, "serve", "--manifest", f"{REPO}/manifests/melfa_rv3sb_pg70.toml",
             "--scenario", f"{REPO}/scenarios/bottle.toml", "--control", control, "--robot", robot,
             "--foxglove", fox, "--zenoh-config", config],
            stderr=subprocess.DEVNULL,
        )
        try:
            deadline = time.time() + 30
            while not os.path.exists(control):
                if time.time() > deadline or server.poll() is not None:
                    sys.exit("eima serve did not start")
                time.sleep(0.05)
            c = Control(control)
            c.ask(cmd="subscribe")
            action = open(f"{REPO}/actions/grasp_lift.xml").read()
            figures = {"A": [], "B": []}
            received = []
            for _ in range(rounds):
                for condition in "AB":
                    watchers = Watchers(f"ws://{fox}", endpoint, robot) if condition == "B" else None
                    job = c.ask(cmd="submit", action=action)["id"]
                    report = c.outcome(job)["report"]
                    if watchers:
                        time.sleep(0.2)
                        watchers.close()
                        received.append(dict(watchers.count))
                    figures[condition].append(report["realtime"])
                    c.ask(cmd="reset")
            status = c.ask(cmd="status")
        finally:
            server.terminate()
            server.wait(timeout=20)

    def med(condition, key):
        return statistics.median(r[key] for r in figures[condition])

    a99, b99 = med("A", "lateness_p99_us"), med("B", "lateness_p99_us")
    print("## `eima serve`: tick lateness with a live viewer and a Zenoh subscriber")
    print(
        f"The grasp-and-lift on the Melfa at 1 kHz wall-clock under `eima serve`, {rounds} actions per condition, "
        "alternated: A nobody watching; B a Foxglove WebSocket client subscribed to every topic and a Zenoh "
        "subscriber on `eima/<robot>/**` (`scripts/serve_lateness.py`). Goal: B's p99 at most A's + 50 µs."
    )
    print()
    print("| | p50 µs | p99 µs | max µs | overruns |")
    print("|---|---|---|---|---|")
    for condition, label in (("A", "A: no watchers"), ("B", "B: Foxglove + Zenoh")):
        print(
            f"| {label} | {med(condition, 'lateness_p50_us'):.0f} | {med(condition, 'lateness_p99_us'):.0f} | "
            f"{med(condition, 'lateness_max_us'):.0f} | {med(condition, 'overruns'):.0f} |"
        )
    print()
    verdict = "met" if b99 <= a99 + 50 else "**not met**"
    print(f"B − A at p99: {b99 - a99:+.0f} µs (goal ≤ +50 µs: {verdict}). Messages the watchers read per action "
          f"(median): Foxglove {statistics.median(r['foxglove'] for r in received):.0f}, Zenoh "
          f"{statistics.median(r['zenoh'] for r in received):.0f}; over the whole run, Foxglove messages dropped for "
          f"a slow client: {status.get('foxglove', {}).get('dropped')}; Zenoh telemetry left out by its 50 Hz "
          f"decimation: {status.get('zenoh', {}).get('dropped')}.")


if __name__ == "__main__":
    main()
