"""A Python client for a running `uplan launch`, on eclipse-zenoh.

It speaks the run's client API (docs/python.md): JSON by name over the run's Zenoh
router. Watch the decisions, set a goal, report what a sensor observed::

    from uplan_client import Client

    with Client("tcp/127.0.0.1:7447") as run:
        print(run.info["agents"])
        record = run.next_record(timeout=5)     # one tick: state, plan, decisions
        tick = run.set_goal({"sent-r1": "t"})   # applies from this tick on
        run.observe({"pos-r2": "crater"})       # overwrites the world's state

As a command: ``python uplan_client.py --connect ENDPOINT watch | goal V=C,... |
observe V=C,...``.

Only the standard library and `eclipse-zenoh` (PyPI, 1.10) are needed.
"""

from __future__ import annotations

import argparse
import json
import queue
import sys
import time
from typing import Any, Iterator, Optional

import zenoh

__all__ = ["Client", "UplanError"]


class UplanError(Exception):
    """The run refused a request, or could not be reached; the message says why."""


def _config(endpoint: str, config_file: Optional[str]) -> "zenoh.Config":
    conf = zenoh.Config.from_file(config_file) if config_file else zenoh.Config()
    # A client of the run's router on this host: no scouting, one known endpoint.
    conf.insert_json5("mode", '"client"')
    conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    return conf


class Client:
    """A connection to one run.

    endpoint: the router, as `uplan launch` prints it (``router tcp/127.0.0.1:PORT``).
    run: the run id; ``None`` takes the one run on that router (an error if there are
    several). config_file: a Zenoh JSON5 configuration, e.g. with user and password when
    the run's router requires them. timeout: seconds to wait for a reply.
    """

    def __init__(
        self,
        endpoint: str,
        run: Optional[str] = None,
        config_file: Optional[str] = None,
        timeout: float = 5.0,
    ) -> None:
        self.timeout = timeout
        self._session = zenoh.open(_config(endpoint, config_file))
        self._records: "queue.Queue[dict]" = queue.Queue()
        self._subscriber = None
        try:
            self.info = self._discover(run)
            self.run = self.info["run"]
            self._subscriber = self._session.declare_subscriber(
                self._key("decisions"), self._on_record
            )
        except BaseException:
            self._session.close()
            raise

    # -- connection ------------------------------------------------------------------

    def _key(self, what: str, run: Optional[str] = None) -> str:
        return f"uplan/{run or self.run}/client/{what}"

    def _discover(self, run: Optional[str]) -> dict:
        """The run's info. A router can be up a moment before the run declares its
        keys, so an empty answer is asked again until the timeout."""
        until = time.monotonic() + self.timeout
        while True:
            infos = []
            for reply in self._session.get(
                self._key("info", run or "*"), timeout=self.timeout
            ):
                if reply.ok is not None:
                    infos.append(json.loads(reply.ok.payload.to_bytes()))
            if len(infos) == 1:
                return infos[0]
            if len(infos) > 1:
                runs = ", ".join(sorted(i["run"] for i in infos))
                raise UplanError(f"several runs on this router ({runs}): name one with run=")
            if time.monotonic() > until:
                what = f"run '{run}'" if run else "a run"
                raise UplanError(f"no answer from {what} within {self.timeout} s")
            time.sleep(0.05)

    def close(self) -> None:
        if self._subscriber is not None:
            self._subscriber.undeclare()
            self._subscriber = None
        self._session.close()

    def __enter__(self) -> "Client":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    # -- decisions -------------------------------------------------------------------

    def _on_record(self, sample: "zenoh.Sample") -> None:
        try:
            self._records.put(json.loads(sample.payload.to_bytes()))
        except ValueError:
            pass  # not a record of ours: never trusted, never a crash

    def next_record(self, timeout: Optional[float] = None) -> dict:
        """The next tick's record (state, goal, executed, plan, cost, decisions, ...),
        in order; records that came while no one asked are kept. Raises UplanError when
        none comes within `timeout` seconds (default: the client's)."""
        try:
            return self._records.get(timeout=self.timeout if timeout is None else timeout)
        except queue.Empty:
            raise UplanError(f"no tick record within {timeout or self.timeout} s") from None

    def records(self, timeout: Optional[float] = None) -> Iterator[dict]:
        """Every record from now on, until none comes within `timeout` seconds."""
        while True:
            try:
                yield self.next_record(timeout)
            except UplanError:
                return

    # -- changes ---------------------------------------------------------------------

    def _change(self, what: str, assignment: dict, ack: bool) -> Optional[int]:
        payload = json.dumps(assignment)
        if not ack:
            self._session.put(self._key(what), payload)
            return None
        answers = list(self._session.get(self._key(what), payload=payload, timeout=self.timeout))
        if not answers:
            raise UplanError(f"run '{self.run}' is gone: no one answered the {what}")
        reply = answers[0]
        if reply.ok is not None:
            return int(json.loads(reply.ok.payload.to_bytes())["applies_from_tick"])
        text = reply.err.payload.to_bytes().decode("utf-8", "replace")
        try:
            text = json.loads(text)["error"]
        except (ValueError, KeyError, TypeError):
            pass  # a Zenoh error (e.g. a timeout), not the run's answer
        raise UplanError(text)

    def set_goal(self, goal: dict, ack: bool = True) -> Optional[int]:
        """Replace the goal: ``{"variable": "value", ...}``, any subset; ``{}`` always
        holds. Returns the first tick that has it (ack=False: fire and forget)."""
        return self._change("goal", goal, ack)

    def observe(self, values: dict, ack: bool = True) -> Optional[int]:
        """Report observed values: they overwrite the world's state before the next tick.
        Returns that tick (ack=False: fire and forget)."""
        return self._change("observation", values, ack)


def _pairs(text: str) -> dict:
    out = {}
    for item in filter(None, (p.strip() for p in text.split(","))):
        name, eq, value = item.partition("=")
        if not eq:
            raise argparse.ArgumentTypeError(f"'{item}' is not V=C")
        out[name.strip()] = value.strip()
    return out


def main(argv: Optional[list] = None) -> int:
    p = argparse.ArgumentParser(
        description="Watch and steer a running `uplan launch`.",
        epilog="examples:\n"
        "  uplan_client.py --connect tcp/127.0.0.1:7447 watch --ticks 5\n"
        "  uplan_client.py --connect tcp/127.0.0.1:7447 goal sent-r1=t,sent-r2=t\n"
        "  uplan_client.py --connect tcp/127.0.0.1:7447 observe pos-r2=crater",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--connect", required=True, metavar="ENDPOINT", help="the run's router")
    p.add_argument("--run", help="the run id (default: the one run on the router)")
    p.add_argument("--config", metavar="FILE", help="a Zenoh JSON5 configuration")
    p.add_argument("--timeout", type=float, default=5.0, metavar="S")
    sub = p.add_subparsers(dest="command", required=True)
    w = sub.add_parser("watch", help="print each tick's record as a JSON line")
    w.add_argument("--ticks", type=int, default=0, help="stop after this many (0: never)")
    sub.add_parser("info", help="print the run's variables, operators and agents")
    for name in ("goal", "observe"):
        sub.add_parser(name).add_argument("assignment", type=_pairs, metavar="V=C,...")
    a = p.parse_args(argv)
    try:
        with Client(a.connect, a.run, a.config, a.timeout) as run:
            if a.command == "info":
                print(json.dumps(run.info, indent=2))
            elif a.command == "watch":
                for i, record in enumerate(run.records(timeout=max(a.timeout, 60.0))):
                    print(json.dumps(record), flush=True)
                    if a.ticks and i + 1 >= a.ticks:
                        break
            else:
                change = run.set_goal if a.command == "goal" else run.observe
                print(f"applies from tick {change(a.assignment)}")
    except UplanError as e:
        print(f"uplan_client: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
