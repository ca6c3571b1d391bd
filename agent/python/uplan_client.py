"""A Python client for a running `uplan launch`, on eclipse-zenoh.

It speaks the run's client API (docs/python.md): JSON by name over the run's Zenoh
router. Watch the decisions, set a goal, report what a sensor observed::

    from uplan_client import Client

    with Client("tcp/127.0.0.1:7447") as run:
        print(run.info["agents"])
        record = run.next_record(timeout=5)     # one tick: state, plan, decisions
        tick = run.set_goal({"sent-r1": "t"})   # applies from this tick on
        run.observe({"pos-r2": "crater"})       # overwrites the world's state

As a command: ``python uplan_client.py --connect ENDPOINT watch | info | goal V=C,... |
observe V=C,...`` (a variable named twice, or none, is refused with exit status 2).

Only the standard library and `eclipse-zenoh` (PyPI, 1.10) are needed.
"""

from __future__ import annotations

import argparse
import json
import sys
import threading
import time
from collections import deque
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


def _zenoh_text(e: Exception) -> str:
    """A Zenoh error's message without the Rust source location it ends with."""
    text = str(e)
    at = text.rfind(" at /")
    return text[:at].rstrip() if at > 0 else text


# How much of a text a message quotes, in characters, as the run's own errors do: enough
# to recognise it, while a payload of megabytes still makes a message of one line.
_ECHO_CHARS = 64


def _echo(text: str) -> str:
    return text if len(text) <= _ECHO_CHARS else text[:_ECHO_CHARS] + "…"


def _payload_text(payload: "zenoh.ZBytes") -> str:
    """A payload to quote in a message: decoded leniently, shortened."""
    return repr(_echo(payload.to_bytes().decode("utf-8", "replace")))


def _run_error(payload: "zenoh.ZBytes") -> Optional[str]:
    """The message of the run's error reply ``{"status": "error", "error": "..."}``, or
    None for an error reply that is not the run's (Zenoh's own, e.g. a timeout)."""
    try:
        v = json.loads(payload.to_bytes())
    except ValueError:
        return None
    if isinstance(v, dict) and v.get("status") == "error" and isinstance(v.get("error"), str):
        return v["error"]
    return None


# What every run's info reply holds (docs/python.md, The keys).
_INFO_FIELDS = ("run", "fingerprint", "levels", "ticks", "tick_ms", "agents", "root",
                "variables", "operators")


def _info(sample: "zenoh.Sample") -> dict:
    """A run's info reply, checked: a JSON object with every field, on the key of the run
    it names."""
    key = str(sample.key_expr)
    try:
        info = json.loads(sample.payload.to_bytes())
    except ValueError as e:
        raise UplanError(f"the info reply on {key} is not JSON ({e}): "
                         f"{_payload_text(sample.payload)}") from None
    if not isinstance(info, dict):
        raise UplanError(f"the info reply on {key} is not a JSON object: "
                         f"{_payload_text(sample.payload)}")
    missing = [f for f in _INFO_FIELDS if f not in info]
    if missing:
        raise UplanError(f"the info reply on {key} lacks {', '.join(missing)}")
    run = info["run"]
    if not isinstance(run, str) or key != f"uplan/{run}/client/info":
        raise UplanError(
            f"the info reply on {key} names run {run!r}: a run answers on its own key, "
            f"uplan/RUN/client/info"
        )
    return info


class Client:
    """A connection to one run.

    endpoint: the router, as `uplan launch` prints it (``router tcp/127.0.0.1:PORT``).
    run: the run id; ``None`` takes the one run on that router (an error if there are
    several). config_file: a Zenoh JSON5 configuration, e.g. with user and password when
    the run's router requires them. timeout: seconds to wait for a reply. max_records:
    how many records are kept while no one reads them; past it the oldest is dropped and
    counted in `dropped_records`.

    `ended` is None while the run goes on, and the run's end message once it has ended
    (``{"run", "ticks", "last_tick", "interrupted"}``).

    Every failure raises UplanError, with what was asked of whom: a router that cannot be
    reached, a run that does not answer, an answer that is not the run's.
    """

    def __init__(
        self,
        endpoint: str,
        run: Optional[str] = None,
        config_file: Optional[str] = None,
        timeout: float = 5.0,
        max_records: int = 1000,
    ) -> None:
        if max_records < 1:
            raise UplanError(f"max_records must be at least 1, not {max_records}")
        self.endpoint = endpoint
        self.timeout = timeout
        # Filled by Zenoh's threads, emptied by the caller's: one lock for both.
        self._records: deque = deque(maxlen=max_records)
        self._arrived = threading.Condition()
        self.dropped_records = 0
        self.ended: Optional[dict] = None
        try:
            self._session = zenoh.open(_config(endpoint, config_file))
        except zenoh.ZError as e:
            raise UplanError(f"cannot connect to the router {endpoint}: {_zenoh_text(e)}") from None
        self._subscribers: list = []
        try:
            self.info = self._discover(run)
            self.run = self.info["run"]
            for what, callback in (("decisions", self._on_record), ("end", self._on_end)):
                self._subscribers.append(
                    self._session.declare_subscriber(self._key(what), callback)
                )
        except zenoh.ZError as e:
            self._session.close()
            raise UplanError(f"run on {endpoint}: {_zenoh_text(e)}") from None
        except BaseException:
            self._session.close()
            raise

    # -- connection ------------------------------------------------------------------

    def _key(self, what: str, run: Optional[str] = None) -> str:
        return f"uplan/{run or self.run}/client/{what}"

    def _get(self, key: str, payload: Optional[str] = None) -> list:
        """Every reply to a query on `key`, unconsolidated: Zenoh's default keeps one
        reply per key, so two runs (or a run and an impostor) answering on one key would
        reach us as one, and we could not refuse the ambiguity."""
        try:
            return list(
                self._session.get(
                    key,
                    payload=payload,
                    consolidation=zenoh.ConsolidationMode.NONE,
                    timeout=self.timeout,
                )
            )
        except zenoh.ZError as e:
            raise UplanError(f"query on {key} via {self.endpoint}: {_zenoh_text(e)}") from None

    def _discover(self, run: Optional[str]) -> dict:
        """The run's info. A router can be up a moment before the run declares its
        keys, so an empty answer is asked again until the timeout. Each run answers on
        its own key, `uplan/RUN/client/info`; a reply that is not that is refused, not
        skipped, so that a second run or an impostor is seen rather than guessed past."""
        key = self._key("info", run or "*")
        until = time.monotonic() + self.timeout
        while True:
            by_run: dict = {}
            errors = []
            for reply in self._get(key):
                if reply.ok is None:
                    errors.append(_payload_text(reply.err.payload))
                    continue
                info = _info(reply.ok)
                by_run.setdefault(info["run"], []).append(info)
            if run is not None and set(by_run) - {run}:
                raise UplanError(f"an answer on {key} names another run: {sorted(by_run)}")
            if len(by_run) > 1:
                runs = ", ".join(sorted(by_run))
                raise UplanError(f"several runs on this router ({runs}): name one with run=")
            if len(by_run) == 1:
                (name, infos), = by_run.items()
                if len(infos) > 1:
                    raise UplanError(
                        f"{len(infos)} answers claim to be run '{name}' on "
                        f"uplan/{name}/client/info: another program answers on the run's "
                        "keys (docs/python.md, Who may steer)"
                    )
                return infos[0]
            what = f"run '{run}'" if run else "a run"
            if errors:
                # A Zenoh error (a queryable that never answered times out) waited the
                # whole timeout already.
                raise UplanError(
                    f"no answer from {what} on {self.endpoint} within {self.timeout} s: "
                    f"the query on {key} got {', '.join(errors)}"
                )
            if time.monotonic() > until:
                raise UplanError(f"no answer from {what} on {self.endpoint} within {self.timeout} s")
            time.sleep(0.05)

    def close(self) -> None:
        for subscriber in self._subscribers:
            subscriber.undeclare()
        self._subscribers = []
        self._session.close()

    def __enter__(self) -> "Client":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    # -- decisions -------------------------------------------------------------------

    def _on_record(self, sample: "zenoh.Sample") -> None:
        try:
            record = json.loads(sample.payload.to_bytes())
        except ValueError:
            return  # not a record of ours: never trusted, never a crash
        if not isinstance(record, dict):
            return
        with self._arrived:
            if len(self._records) == self._records.maxlen:
                self.dropped_records += 1
            self._records.append(record)
            self._arrived.notify_all()

    def _on_end(self, sample: "zenoh.Sample") -> None:
        try:
            end = json.loads(sample.payload.to_bytes())
        except ValueError:
            return
        if not isinstance(end, dict) or end.get("run") != self.run:
            return
        with self._arrived:
            self.ended = end
            self._arrived.notify_all()

    def _end_text(self) -> str:
        """How the run ended, once it has (`ended` is set)."""
        end = self.ended
        how = " (interrupted)" if end.get("interrupted") else ""
        if end.get("last_tick") is None:
            return f"run '{self.run}' ended before its first tick{how}"
        return f"run '{self.run}' ended at tick {end['last_tick']}{how}"

    def _after_end(self, what: str) -> UplanError:
        """The refusal of a change `what` sent after the run ended."""
        return UplanError(f"{what}: {self._end_text()}; nothing applies after it")

    def next_record(self, timeout: Optional[float] = None) -> dict:
        """The next tick's record (state, goal, executed, plan, cost, decisions, ...),
        in order; records that came while no one asked are kept (up to max_records, the
        oldest dropped first). Raises UplanError when none comes within `timeout` seconds
        (default: the client's), and once the run has ended and every record is read."""
        wait = self.timeout if timeout is None else timeout
        with self._arrived:
            if not self._arrived.wait_for(
                lambda: self._records or self.ended is not None, timeout=wait
            ):
                raise UplanError(f"no tick record from run '{self.run}' within {wait} s")
            if self._records:
                return self._records.popleft()
            raise UplanError(self._end_text())

    def records(self, timeout: Optional[float] = None) -> Iterator[dict]:
        """Every record from now on, until the run ends or none comes within `timeout`
        seconds (`ended` tells which)."""
        while True:
            try:
                yield self.next_record(timeout)
            except UplanError:
                return

    # -- changes ---------------------------------------------------------------------

    def _change(self, what: str, assignment: dict, ack: bool) -> Optional[int]:
        key = self._key(what)
        if self.ended is not None:
            # No one takes changes any more; a put would vanish without a word.
            raise self._after_end(what)
        try:
            payload = json.dumps(assignment)
        except (TypeError, ValueError) as e:
            raise UplanError(f"{what}: not JSON: {_echo(str(e))}") from None
        if not ack:
            try:
                self._session.put(key, payload)
            except zenoh.ZError as e:
                raise UplanError(f"{what} to run '{self.run}': {_zenoh_text(e)}") from None
            return None
        # The run answers on its own key, or with an error reply (which has none). Anything
        # else answering is not the run; and when two answer, nothing tells which is, so
        # neither is believed.
        answers, zenoh_errors = [], []  # answers: (sample, None) or (None, the run's error)
        for reply in self._get(key, payload):
            if reply.ok is not None:
                if str(reply.ok.key_expr) == key:
                    answers.append((reply.ok, None))
            elif (error := _run_error(reply.err.payload)) is not None:
                answers.append((None, error))
            else:
                zenoh_errors.append(_payload_text(reply.err.payload))
        if len(answers) > 1:
            raise UplanError(
                f"{len(answers)} answers to the {what} on {key}, not one: another program "
                "answers on the run's keys (docs/python.md, Who may steer); none is "
                "trusted, and the run may have applied the change"
            )
        if not answers:
            if self.ended is not None:
                # The run stopped taking changes as it ended, just before this one came.
                raise self._after_end(what)
            if zenoh_errors:
                raise UplanError(
                    f"no answer from run '{self.run}' to the {what} within {self.timeout} s: "
                    f"{', '.join(zenoh_errors)}"
                )
            # A query that the router's access control denies is dropped as silently.
            raise UplanError(
                f"no one answered the {what} on {key}: run '{self.run}' is gone, or the "
                "router's access control denies this user the query (docs/python.md, "
                "Who may steer)"
            )
        ok, error = answers[0]
        if error is not None:
            raise UplanError(error)
        try:
            return int(json.loads(ok.payload.to_bytes())["applies_from_tick"])
        except (ValueError, KeyError, TypeError):
            raise UplanError(
                f"run '{self.run}' answered the {what} with something else than "
                f"{{\"status\": \"ok\", \"applies_from_tick\": T}}: "
                f"{_payload_text(ok.payload)}"
            ) from None

    def set_goal(self, goal: dict, ack: bool = True) -> Optional[int]:
        """Replace the goal: ``{"variable": "value", ...}``, any subset; ``{}`` always
        holds. Returns the first tick that has it (ack=False: fire and forget)."""
        return self._change("goal", goal, ack)

    def observe(self, values: dict, ack: bool = True) -> Optional[int]:
        """Report observed values: they overwrite the world's state before the next tick.
        Returns that tick (ack=False: fire and forget)."""
        return self._change("observation", values, ack)


def _pairs(texts: list) -> dict:
    """The command line's ``V=C,V=C ...`` (one or more words) as a dict. Refused, as
    `uplan` refuses them: an item that is not V=C, a variable named twice (a dict would
    keep the last silently), and nothing at all — the empty goal, which always holds, is
    ``set_goal({})`` from Python, never a slip of the shell."""
    out: dict = {}
    for item in (p.strip() for text in texts for p in text.split(",")):
        if not item:
            continue
        name, eq, value = (x.strip() for x in item.partition("="))
        if not eq or not name:
            raise ValueError(f"'{_echo(item)}' is not V=C")
        if name in out:
            raise ValueError(f"variable '{_echo(name)}' given twice")
        out[name] = value
    if not out:
        raise ValueError("no V=C given")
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
        sub.add_parser(name).add_argument("assignment", nargs="+", metavar="V=C,...")
    a = p.parse_args(argv)
    if a.command in ("goal", "observe"):
        try:
            a.assignment = _pairs(a.assignment)
        except ValueError as e:
            p.error(f"{a.command}: {e}")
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
                    # The records stopped: say why, the run's end or a silent run.
                    if run.ended is None:
                        raise UplanError(f"no tick record from run '{run.run}' within "
                                         f"{max(a.timeout, 60.0)} s")
                    print(f"uplan_client: {run._end_text()}", file=sys.stderr)
            else:
                change = run.set_goal if a.command == "goal" else run.observe
                print(f"applies from tick {change(a.assignment)}")
    except UplanError as e:
        print(f"uplan_client: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
