"""Drive a running `uplan launch` of domains/rovers.dom through the Python client and
check what the run does: records arrive tick after tick, a new goal applies from the tick
the reply names and is reached by the agents, an observation overwrites the state of
that tick, and bad requests are refused with a message that names the fault.

Usage: check_client.py ENDPOINT [steer|ends|interrupted]. Prints one JSON line of
findings; exits 1 with the failed check on stderr.

- steer (the default): a run of --ticks 0, steered as above.
- ends: a run of --ticks 3 whose agents join late, r2 killed in the last tick: changes
  sent before the first tick are refused, and so are those sent during the last tick;
  the run's end is said, and nothing more is sent.
- interrupted: a run of --ticks 0 with long ticks: a goal is accepted for the next tick,
  then (a first line, "pending", tells the test to send SIGINT) the run's end is said.
"""

import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "agent" / "python"))

import zenoh  # noqa: E402
from uplan_client import Client, UplanError, _config  # noqa: E402

MAX_TICKS = 60  # records to wait for any one outcome


def until(run, what, pred):
    """Read records until `pred` holds for one; return it."""
    for _ in range(MAX_TICKS):
        r = run.next_record(timeout=10)
        check_record(r)
        if pred(r):
            return r
    raise AssertionError(f"{what}: not within {MAX_TICKS} ticks")


def holds(r):
    """Does the record's state satisfy its goal? Worked out here, not read from the run."""
    return all(r["state"][v] == c for v, c in r["goal"].items())


def check_record(r):
    assert r["goal_holds"] == holds(r), r
    # A coordinated tick's joint plan costs what the centralized evaluation says.
    if r["coordinated"]:
        assert r["cost"] == r["centralized_cost"], r
    assert len(r["decisions"]) == 2, r
    assert {d["agent"] for d in r["decisions"]} == {"r1", "r2"}, r
    # Every field in every decision, whether the agent decided or not.
    for d in r["decisions"]:
        assert isinstance(d["stale_children"], list), r
        assert d["mode"] in ("coordinated", "fallback", "down", "missing"), r


def refused(call, needle):
    try:
        call()
    except UplanError as e:
        assert needle in str(e), f"{needle!r} not in {e}"
        return str(e)
    raise AssertionError(f"accepted, expected an error with {needle!r}")


def impostors(endpoint, found):
    """Other programs answering on a run's keys: a second run on the router, one that
    claims to be this run, one that answers its goal queries, and broken ones. The
    client must see each and refuse, not pick one answer."""
    fake = zenoh.open(_config(endpoint, None))
    held = []  # queries kept unanswered, so that their getter times out
    try:
        # Each run answers on its own key, whatever the query's wildcard.
        replies = list(fake.get("uplan/*/client/info", timeout=10,
                                consolidation=zenoh.ConsolidationMode.NONE))
        assert len(replies) == 1 and replies[0].ok is not None, replies
        info = json.loads(replies[0].ok.payload.to_bytes())
        name = info["run"]
        assert str(replies[0].ok.key_expr) == f"uplan/{name}/client/info", replies[0].ok.key_expr

        def answer(key, payload):
            return fake.declare_queryable(key, lambda q: q.reply(key, payload))

        other = answer("uplan/OTHER/client/info", json.dumps(dict(info, run="OTHER")))
        errors = [refused(lambda: Client(endpoint, timeout=2),
                          f"several runs on this router ({', '.join(sorted([name, 'OTHER']))}): name one with run=")]
        with Client(endpoint, run=name, timeout=2) as run:
            assert run.run == name
        other.undeclare()

        twin = answer(f"uplan/{name}/client/info", json.dumps(info))
        errors.append(refused(lambda: Client(endpoint, timeout=2),
                              f"2 answers claim to be run '{name}'"))
        twin.undeclare()

        # A forged acknowledgement beside the run's own refusal: neither is believed.
        goal_key = f"uplan/{name}/client/goal"
        forged = answer(goal_key, json.dumps({"status": "ok", "applies_from_tick": 999999}))
        with Client(endpoint, run=name, timeout=2) as run:
            errors.append(refused(lambda: run.set_goal({"nope": "t"}), "2 answers to the goal"))
        forged.undeclare()

        # Broken answers and no answer at all, each said with what was asked of whom.
        bad = answer("uplan/BAD/client/info", "not JSON")
        errors.append(refused(lambda: Client(endpoint, run="BAD", timeout=2),
                              "the info reply on uplan/BAD/client/info is not JSON"))
        bad.undeclare()
        slow = fake.declare_queryable("uplan/SLOW/client/info", held.append)
        errors.append(refused(lambda: Client(endpoint, run="SLOW", timeout=1),
                              "no answer from run 'SLOW'"))
        assert "Timeout" in errors[-1], errors[-1]
        slow.undeclare()
        errors.append(refused(lambda: Client("tcp/127.0.0.1:1", timeout=1),
                              "cannot connect to the router tcp/127.0.0.1:1"))
        found["impostor_errors"] = errors
    finally:
        held.clear()
        fake.close()


def main(endpoint):
    found = {}
    impostors(endpoint, found)
    with Client(endpoint, timeout=10) as run:
        info = run.info
        assert info["agents"] == ["r1", "r2"], info
        assert info["variables"]["pos-r1"] == ["base", "ridge", "crater"], info
        assert any(o["name"] == "transmit[r1]" and o["agent"] == "r1" for o in info["operators"])

        first = run.next_record(timeout=10)
        check_record(first)
        assert first["goal"] == {"pos-r1": "ridge"}, first

        # A new goal: from the tick the reply names, and no earlier.
        goal = {"sent-r1": "t", "sent-r2": "t"}
        t = run.set_goal(goal)
        at = until(run, "the goal's tick", lambda r: r["tick"] >= t)
        assert at["tick"] == t and at["goal"] == goal and at["goal_set_by_client"], at
        reached = until(run, "the new goal reached", holds)
        assert reached["goal"] == goal
        found["goal_from_tick"], found["goal_reached_at"] = t, reached["tick"]

        # An observation: sent-r1 is lost. It is the state of the tick the reply names;
        # the rovers then send again.
        t2 = run.observe({"sent-r1": "f"})
        at = until(run, "the observation's tick", lambda r: r["tick"] >= t2)
        assert at["tick"] == t2, at
        assert at["state"]["sent-r1"] == "f" and at["observed"] == {"sent-r1": "f"}, at
        assert not holds(at), at
        again = until(run, "the goal reached again", holds)
        found["observed_at"], found["reached_again_at"] = t2, again["tick"]

        # Bad requests: a clear error, nothing applied.
        found["errors"] = [
            refused(lambda: run.set_goal({"nope": "t"}), "unknown variable 'nope'"),
            refused(lambda: run.observe({"pos-r1": "moon"}), "'pos-r1' has no value 'moon'"),
            refused(lambda: run.observe({}), "at least one"),
            refused(lambda: run.set_goal({"pos-r1": 1}), "must be a string"),
        ]
        # What the run quotes back of a huge request is short.
        long = refused(lambda: run.set_goal({"x" * 100_000: "t"}),
                       f"unknown variable '{'x' * 64}…'")
        assert len(long) < 400, len(long)
        found["errors"].append(long[:80])
        replies = list(run._session.get(run._key("goal"), payload=b"pos-r1=base", timeout=10))
        assert len(replies) == 1 and replies[0].err is not None, replies
        assert b"not a JSON object" in replies[0].err.payload.to_bytes()

        # Fire and forget: a put is applied at a next tick; a bad one is listed there.
        run.observe({"pos-r2": "base"}, ack=False)
        until(run, "the put observation", lambda r: r["observed"] == {"pos-r2": "base"})
        run.set_goal({"nope": "x"}, ack=False)
        bad = until(run, "the refused put", lambda r: r["client_rejected"])
        assert bad["client_rejected"][0]["key"] == "goal", bad
        assert "unknown variable 'nope'" in bad["client_rejected"][0]["error"], bad
        assert bad["goal"] == goal, bad
        found["last_tick"] = bad["tick"]

    # A reader that falls behind: the oldest records go, and are counted.
    with Client(endpoint, timeout=10, max_records=2) as run:
        for _ in range(200):
            if run.dropped_records:
                break
            time.sleep(0.05)
        assert run.dropped_records >= 1, "no record dropped while no one read"
        # The two kept are the newest: the record after them is the next tick's. (Had
        # the newest been dropped, the two kept would be old, and the next one far on.)
        a, b, c = run.next_record(), run.next_record(), run.next_record()
        assert b["tick"] == a["tick"] + 1 and c["tick"] == b["tick"] + 1, \
            (a["tick"], b["tick"], c["tick"])
        found["dropped_records"] = run.dropped_records
    print(json.dumps(found))


def ends(endpoint):
    found = {}
    with Client(endpoint, timeout=10) as run:
        last = run.info["ticks"] - 1
        # The agents are still joining: nothing to apply a change to yet.
        run.observe({"pos-r2": "base"}, ack=False)
        found["before_start"] = refused(lambda: run.set_goal({"sent-r1": "t"}),
                                        "goal: the run has not started")
        first = run.next_record(timeout=30)
        check_record(first)
        assert first["tick"] == 0, first
        assert [r["key"] for r in first["client_rejected"]] == ["observation"], first
        assert "the run has not started" in first["client_rejected"][0]["error"], first
        assert first["observed"] == {}, first
        # A tick's record comes at the end of its period, just before the next tick is
        # published: from here on the last tick is under way, and no change can apply
        # any more. Refused, not promised.
        until(run, "the tick before the last", lambda r: r["tick"] == last - 1)
        # The world publishes the last tick a few ms after that record; the tick then
        # lasts its whole period (--tick-ms 2000). A moment in, it is surely under way.
        time.sleep(0.3)
        run.observe({"pos-r2": "base"}, ack=False)
        found["after_last"] = refused(
            lambda: run.set_goal({"sent-r1": "t"}),
            f"goal: the run ends with tick {last}; nothing applies after it")
        final = run.next_record(timeout=30)
        check_record(final)
        assert final["tick"] == last, final
        # r2 was killed at the start of the last tick: no decision, every field there.
        down = [d for d in final["decisions"] if d["agent"] == "r2"]
        assert down == [{"tick": last, "agent": "r2", "ops": [], "mode": "down", "cost": None,
                         "entry": None, "latency_us": None, "stale_children": []}], down
        assert [r["key"] for r in final["client_rejected"]] == ["observation"], final
        assert "nothing applies after it" in final["client_rejected"][0]["error"], final
        # Then the end, said at once rather than waited out.
        found["end"] = refused(lambda: run.next_record(timeout=60), f"ended at tick {last}")
        assert list(run.records(timeout=60)) == []
        assert run.ended == {"run": run.run, "ticks": last + 1, "last_tick": last,
                             "interrupted": False}, run.ended
        # No change is sent into a run that has ended, acknowledged or not.
        found["after_end"] = refused(lambda: run.observe({"pos-r2": "base"}, ack=False),
                                     f"observation: run '{run.run}' ended at tick {last}")
    print(json.dumps(found))


def interrupted(endpoint):
    found = {}
    with Client(endpoint, timeout=10) as run:
        r = run.next_record(timeout=30)
        check_record(r)
        # Tick r's record comes at the end of its period, just before tick r + 1 starts.
        # A moment later that tick is under way, waiting out its long period: a goal now
        # is for tick r + 2, which the interrupt will not let come.
        time.sleep(0.5)
        t = run.set_goal({"sent-r1": "t"})
        assert t == r["tick"] + 2, (t, r["tick"])
        found["pending_from"] = t
        # Nothing comes within 0 s, and the message says 0 s.
        refused(lambda: run.next_record(timeout=0), "within 0 s")
        print(json.dumps({"pending": t}), flush=True)
        # The interrupted tick's record may still come; then the end.
        ticks = [rec["tick"] for rec in run.records(timeout=60)]
        assert ticks in ([], [t - 1]), ticks
        found["end"] = refused(lambda: run.next_record(timeout=0), "(interrupted)")
        assert run.ended["interrupted"] is True, run.ended
    print(json.dumps(found))


if __name__ == "__main__":
    try:
        mode = sys.argv[2] if len(sys.argv) > 2 else "steer"
        {"steer": main, "ends": ends, "interrupted": interrupted}[mode](sys.argv[1])
    except (AssertionError, UplanError) as e:
        print(f"check_client: {type(e).__name__}: {e}", file=sys.stderr)
        sys.exit(1)
