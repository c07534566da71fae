"""Property-based fuzzing of the REST API (hypothesis) against one real `vgc serve`.

The property, for every request: the answer is below 500, a 4xx body is the API's
``{"error": code, "message": sentence}``, and a JSON answer is strict JSON (no NaN).
POST /api/trials gets random JSON (random types, NaN/Infinity as raw tokens, huge and
negative numbers, missing, extra and nested fields, broken syntax); the GET routes get
random query strings and path segments. A body that starts a trial is followed by an
emergency stop and a wait, so no trial outlives its example.

What is not drawn, and why (each a product limit reported with the change that added
this file): valid durations stay under 3 s and rates under 2 kHz, because a start plans
the whole trial inside the request (3600 s at 10 kHz: ~100 s and ~10 GB); ``plane=all``
has at most 9 points (41 points answer 225 MB in ~9 s); raw bodies are UTF-8 and nest
shallowly (non-UTF-8 bytes or ~1000 levels of nesting get FastAPI's own 400
``{"detail"}``); path segments never contain '/' (it routes to no endpoint, whose 404 is
Starlette's ``{"detail"}``); the recordings are the server's own (hand-truncated files
still answer 500, see the report).
"""

from __future__ import annotations

import json
import math
import os
import tempfile
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from urllib.parse import quote

import httpx
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st
from hypothesis.configuration import set_hypothesis_home_dir

from tests.server.conftest import Server, start_server, stop_server, wait_status

DONE = ("completed", "stopped", "aborted")
# No example database, and hypothesis's caches outside the repository (not .hypothesis/).
set_hypothesis_home_dir(Path(tempfile.gettempdir()) / "vgc-lab-hypothesis")
# Derandomised, so CI sees the same 150 examples each run (issue 18); VGC_FUZZ_RANDOM=1
# explores new ones, and a failure prints the blob that reproduces it.
FUZZ = settings(max_examples=150, deadline=None, database=None, print_blob=True,
                derandomize=os.environ.get("VGC_FUZZ_RANDOM") != "1",
                suppress_health_check=list(HealthCheck))  # fmt: skip


@dataclass
class Target:
    server: Server
    http: httpx.Client
    recordings: list[str]
    trials: list[str]


@pytest.fixture(scope="module")
def target(tmp_path_factory) -> Iterator[Target]:
    """One server for the module, with recordings of three kinds to aim the names at: a
    completed trial, an aborted one and one too short to have a fluctuation index."""
    server = start_server(tmp_path_factory.mktemp("fuzz"))
    # A fresh connection per request: every example stands alone (uvicorn resets a
    # kept-alive connection after an unhandled error, which would fail the next one).
    http = httpx.Client(base_url=server.url, timeout=30, headers={"Connection": "close"})
    made = []
    for body, estop in (({"controller": "pid", "duration_s": 0.3}, False),
                        ({"controller": "vg", "duration_s": 5.0}, True),
                        ({"path": {"kind": "step"}, "duration_s": 0.02}, False)):  # fmt: skip
        trial = http.post("/api/trials", json=body).json()
        if estop:
            http.post("/api/estop")
        made.append(wait_status(http, trial["id"], timeout=30))
    assert [t["status"] for t in made] == ["completed", "aborted", "completed"]
    assert made[0]["result"]["mean_S"] > 0 and made[2]["result"]["mean_S"] is None
    try:
        yield Target(server, http, [t["recording"] for t in made], [t["id"] for t in made])
    finally:
        http.post("/api/estop")
        http.close()
        stop_server(server)


def check(target: Target, r: httpx.Response) -> None:
    """The property every answer must have."""
    if r.status_code >= 500:
        time.sleep(0.05)  # let the server's traceback reach the log
    where = (f"{r.request.method} {r.request.url} -> {r.status_code}: {r.text[:300]}\n"
             "server log:\n" + target.server.log_tail())  # fmt: skip
    event(f"{r.request.method} {r.request.url.path.split('/')[2]} {r.status_code}")
    assert r.status_code < 500, where
    if r.headers.get("content-type", "").startswith("application/json"):
        body = json.loads(r.text, parse_constant=lambda c: pytest.fail(f"{c} in JSON: {where}"))
        if 400 <= r.status_code < 500:
            assert isinstance(body, dict), where
            assert isinstance(body.get("error"), str) and body["error"], where
            assert isinstance(body.get("message"), str) and body["message"], where
    else:
        assert not 400 <= r.status_code < 500, f"a 4xx without a JSON error body: {where}"


# -- values ----------------------------------------------------------------------------
EDGES = [0, -0.0, 1, -1, 0.5, 5e-324, 1e-308, 1e308, -1e308, 2**53 + 1, 10**30, -(10**30),
         10**400, -(10**400), math.nan, math.inf, -math.inf]  # fmt: skip
numbers = st.one_of(st.sampled_from(EDGES), st.floats(), st.integers())
# No digits: random text must not become a valid duration or rate by coercion.
words = st.text(st.characters(categories=["L", "P", "Zs", "S"]), max_size=10)
leaves = st.one_of(st.none(), st.booleans(), words)
nested = st.recursive(leaves, lambda inner: st.lists(inner, max_size=4)
                      | st.dictionaries(words, inner, max_size=4), max_leaves=10)  # fmt: skip
junk = st.one_of(leaves, nested)  # anything that is not a number
anything = st.recursive(st.one_of(leaves, numbers), lambda inner: st.lists(inner, max_size=4)
                        | st.dictionaries(st.text(max_size=8), inner, max_size=4),
                        max_leaves=15)  # fmt: skip


BAD_DURATIONS = [0, -1, -1e308, 3600.001, 1e9, 1e308, 10**400, math.nan, math.inf, -math.inf]
BAD_RATES = [0, -1000, 9.99, 10000.01, 1e308, 10**400, -(10**400), math.nan, math.inf]


def either(good: st.SearchStrategy) -> st.SearchStrategy:
    return st.one_of(good, good, junk)


def plain(good: st.SearchStrategy) -> st.SearchStrategy:
    return good


def trial_bodies(mix) -> st.SearchStrategy:
    """TrialCreate-shaped bodies; ``mix`` decides how often a field is junk instead."""
    near4, near3 = st.floats(-0.3, 0.3), st.floats(-0.05, 0.05)
    tip = st.tuples(st.floats(-0.1, 0.1), st.floats(-0.1, 0.1), st.floats(0.75, 0.9)).map(list)

    def vector(n: int, near: st.SearchStrategy) -> st.SearchStrategy:
        exact = st.lists(st.one_of(near, near, near, numbers), min_size=n, max_size=n)
        return mix(st.one_of(exact, exact, st.lists(numbers, max_size=n + 2)))

    path = st.fixed_dictionaries({}, optional={
        "kind": mix(st.sampled_from(["step", "line", "circle", "spiral", "waypoints", "x"])),
        "start": vector(4, near4), "end": vector(4, near4), "displacement_m": vector(3, near3),
        "radius_m": mix(st.one_of(st.floats(0.001, 0.1), numbers)),
        "points_m": mix(st.lists(st.one_of(tip, tip, vector(3, st.floats(-1, 1))), max_size=6)),
        "times_s": mix(st.lists(st.one_of(st.floats(0, 20), numbers), max_size=6)),
    })  # fmt: skip
    gain = mix(st.one_of(st.floats(0, 2e4), numbers))
    gains = st.fixed_dictionaries({}, optional={k: gain for k in ("kp", "ki", "kd", "k1", "k2")})
    # Valid durations and rates stay small (planning happens in the request); invalid
    # ones may be anything: negative, zero, too long, too fast, huge, NaN, infinite.
    duration = mix(st.one_of(st.floats(0.005, 3.0), st.sampled_from(BAD_DURATIONS)))
    rate = mix(st.one_of(st.floats(10, 2000), st.sampled_from([10, 1000, *BAD_RATES])))
    optional = {
        "path": mix(path), "controller": mix(st.sampled_from(["pid", "vg", "PID", ""])),
        "gains": mix(gains), "duration_s": duration, "rate_hz": rate,
        "error_source": mix(st.sampled_from(["encoder", "task", "gps"])),
        "record": mix(st.booleans()),
    }  # fmt: skip
    if mix is either:
        optional["surprise"] = anything  # an unknown field
    return st.fixed_dictionaries({}, optional=optional)


@st.composite
def coherent_bodies(draw) -> dict:
    """Bodies that fit together (the path's own fields, the controller's own gains) with
    random values in range: these reach planning, the reachability checks and the loop."""
    maybe = lambda: draw(st.booleans())  # noqa: E731
    kind = draw(st.sampled_from(["step", "line", "circle", "spiral", "waypoints"]))
    angles = st.lists(st.floats(-0.4, 0.4), min_size=4, max_size=4)
    path: dict[str, object] = {"kind": kind}
    if kind in ("step", "line", "circle") and maybe():
        path["start"] = draw(angles)
    if kind == "line" and maybe():
        path["end"] = draw(angles)
    if kind == "circle" and maybe():
        path["radius_m"] = draw(st.floats(1e-6, 0.2))
    if kind == "step" and maybe():
        path["displacement_m"] = draw(st.lists(st.floats(-0.1, 0.1), min_size=3, max_size=3))
    if kind == "waypoints":
        tip = st.tuples(st.floats(-0.1, 0.1), st.floats(-0.1, 0.1), st.floats(0.75, 0.9))
        path["points_m"] = [list(p) for p in draw(st.lists(tip, min_size=2, max_size=6))]
        if maybe():
            steps = draw(st.lists(st.floats(1e-3, 5.0), min_size=len(path["points_m"]) - 1,
                                  max_size=len(path["points_m"]) - 1))  # fmt: skip
            path["times_s"] = [sum(steps[:i]) for i in range(len(steps) + 1)]
    controller = draw(st.sampled_from(["pid", "vg"]))
    names = ("kp", "ki", "kd") if controller == "pid" else ("k1", "ki", "k2")
    body: dict[str, object] = {"path": path, "controller": controller}
    gains = {k: draw(st.floats(0, 2e4)) for k in names if maybe()}
    if gains:
        body["gains"] = gains
    if maybe():
        body["duration_s"] = draw(st.floats(0.005, 3.0))
    if maybe():
        body["rate_hz"] = draw(st.floats(10, 2000))
    if maybe():
        body["error_source"] = draw(st.sampled_from(["encoder", "task"]))
    if maybe():
        body["record"] = maybe()
    return body


MUTABLE = ["path", "controller", "gains", "duration_s", "rate_hz", "error_source", "record",
           "path.kind", "path.start", "path.end", "path.radius_m", "path.points_m",
           "path.times_s", "path.displacement_m"]  # fmt: skip


@st.composite
def mutated_bodies(draw) -> dict:
    """A coherent body with one field replaced by anything (or removed); a duration or
    rate only by an invalid value, so that no example plans a long trial."""
    body = json.loads(json.dumps(draw(coherent_bodies())))
    where = draw(st.sampled_from(MUTABLE))
    bad = {"duration_s": BAD_DURATIONS, "rate_hz": BAD_RATES}.get(where)
    if bad is not None:
        value = draw(st.one_of(st.none(), junk, st.sampled_from(bad)))
    else:
        value = draw(st.one_of(st.none(), junk, numbers, st.lists(numbers, max_size=5)))
    node, key = (body["path"], where[5:]) if where.startswith("path.") else (body, where)
    if value is None:
        node.pop(key, None)
    else:
        node[key] = value
    return body


def _dump(value: object) -> bytes:
    return json.dumps(value, allow_nan=True).encode()  # NaN/Infinity as raw tokens


post_bodies = st.one_of(
    coherent_bodies().map(_dump), mutated_bodies().map(_dump), mutated_bodies().map(_dump),
    trial_bodies(either).map(_dump), trial_bodies(plain).map(_dump), anything.map(_dump),
    st.tuples(trial_bodies(either).map(_dump), st.integers(0, 400)).map(lambda t: t[0][: t[1]]),
    st.text(max_size=64).map(str.encode),
)  # fmt: skip


@FUZZ
@given(body=post_bodies)
def test_post_trials_never_500_and_no_trial_outlives_its_example(target, body):
    r = target.http.post("/api/trials", content=body, headers={"content-type": "application/json"})
    check(target, r)
    assert r.status_code != 409, "a trial was left running by an earlier example"
    if r.status_code == 201:
        trial = r.json()
        assert trial["status"] == "running" and trial["id"]
        stop = target.http.post("/api/estop")
        check(target, stop)
        aborted = stop.json()["trial"]
        assert aborted is None or aborted["id"] == trial["id"]
        assert wait_status(target.http, trial["id"], timeout=30)["status"] in DONE
        assert target.http.get("/api/robot").json()["state"] == "idle"
    else:
        assert r.status_code in (400, 401, 404, 413, 415, 422, 507), r.text


# -- query strings ---------------------------------------------------------------------
num_text = numbers.map(lambda v: repr(v) if isinstance(v, float) else str(v))
text = st.one_of(st.text(max_size=12), num_text)
direction = st.one_of(
    st.sampled_from(["x", "y", "z", "-x", "+y", "1,0,0", "0,0,0", "nan,0,0", "1e308,1e308,0"]),
    st.lists(num_text, min_size=1, max_size=4).map(",".join), text,
)  # fmt: skip
extras = st.lists(st.tuples(st.text(max_size=6), text), max_size=3)
printable = st.characters(min_codepoint=0x20, max_codepoint=0x7E, exclude_characters="#")
raw_query = st.lists(st.one_of(st.text(printable, max_size=8),
                               st.sampled_from(["%", "%0", "%ZZ", "%00", "%FF", "&", "=", "+"])),
                     max_size=8).map("".join)  # fmt: skip


def query(*known: tuple[str, st.SearchStrategy]) -> st.SearchStrategy:
    """Each known parameter absent, once or repeated, plus random extra ones; or a raw
    (possibly malformed) query string."""
    parts = [st.lists(value.map(lambda v, k=k: (k, v)), max_size=2) for k, value in known]
    structured = st.tuples(*parts, extras).map(lambda ps: [kv for p in ps for kv in p])
    return st.one_of(structured, structured, raw_query)


def get(target: Target, path: str, q: list[tuple[str, str]] | str) -> httpx.Response:
    if isinstance(q, str):
        return target.http.get(f"{path}?{q}")
    return target.http.get(path, params=q)


sensitivity_query = st.one_of(
    st.tuples(st.lists(num_text, min_size=4, max_size=4), direction).map(
        lambda cd: [("config", c) for c in cd[0]] + [("direction", cd[1])]),
    query(("config", text), ("config", num_text), ("direction", direction)),
)  # fmt: skip


@FUZZ
@given(q=sensitivity_query)
def test_get_sensitivity_never_500(target, q):
    check(target, get(target, "/api/sensitivity", q))


def _number(text: str) -> float | None:
    try:
        return float(text)
    except ValueError:
        return None


def _small_grid(q: list[tuple[str, str]] | str) -> bool:
    """plane=all with many points is slow and huge (41 points: 225 MB); keep it at 9."""
    if isinstance(q, str):
        return "all" not in q
    if ("plane", "all") not in q:
        return True
    return all((n := _number(v)) is None or not n > 9 for k, v in q if k == "points")


workspace_query = st.one_of(
    query(("direction", direction), ("points", st.one_of(st.integers(-5, 60).map(str), text)),
          ("plane", st.sampled_from(["xz", "yz", "XZ", "", "xy", "all"]))),
    query(("direction", direction), ("points", st.integers(-3, 12).map(str)),
          ("plane", st.just("all"))),
).filter(_small_grid)  # fmt: skip


@FUZZ
@given(q=workspace_query)
def test_get_workspace_never_500(target, q):
    check(target, get(target, "/api/workspace", q))


BAD_NAMES = ["", " ", ".", "..", "x.mcap", "../x.mcap", "..\\x.mcap", "%2e%2e", "a\x00.mcap",
             ".mcap", "X" * 300 + ".mcap", "recordings", "nope"]  # fmt: skip


bad_names = st.one_of(st.sampled_from(BAD_NAMES), st.text(max_size=20))


@FUZZ
@given(q=st.data(), kind=st.sampled_from(["", ".png", ".csv"]))
def test_get_compare_its_png_and_csv_never_500(target, q, kind):
    real = st.sampled_from(target.recordings)
    name = st.one_of(real, bad_names)
    pair = st.tuples(real, real, extras).map(lambda t: [("a", t[0]), ("b", t[1]), *t[2]])
    got = q.draw(st.one_of(pair, query(("a", name), ("b", name))))
    check(target, get(target, f"/api/compare{kind}", got))


def one_segment(text: str) -> str:
    """Names that stay on the route: '/' would address another one, '' the list."""
    return text.replace("/", "_") or "_"


def segment(value: str) -> str:
    """One path segment whatever the text (dots encoded too, so '..' is not resolved)."""
    return quote(value, safe="").replace(".", "%2E")


@FUZZ
@given(q=st.data(), download=st.booleans())
def test_get_recording_by_name_never_500(target, q, download):
    pool = target.recordings + [n.upper() for n in target.recordings] + BAD_NAMES
    name = q.draw(st.one_of(st.sampled_from(pool), st.text(max_size=30)).map(one_segment))
    suffix = q.draw(st.sampled_from(["", "/download", "/series"]))
    points = ("points", st.one_of(st.integers(-5, 200_000).map(str), text))
    check(target, get(target, f"/api/recordings/{segment(name)}{suffix}", q.draw(query(points))))


@FUZZ
@given(body=post_bodies)
def test_post_plan_never_500(target, body):
    """The form's preview plans a trial without running it: the same bodies as a start."""
    r = target.http.post("/api/plan", content=body, headers={"content-type": "application/json"})
    check(target, r)
    assert r.status_code in (200, 400, 422), r.text


csv_cell = st.one_of(num_text, st.sampled_from(["", " ", "x", "1e", "0x10", "nan", "inf"]), words)
csv_rows = st.lists(st.lists(csv_cell, min_size=0, max_size=5).map(",".join), max_size=8)
csv_text = st.one_of(
    st.tuples(st.sampled_from(["x,y,z", "t,x,y,z", "X, Y, Z", "x,y", "", "#c"]), csv_rows)
    .map(lambda hr: "\n".join([hr[0], *hr[1]])),
    st.text(max_size=200),
)  # fmt: skip


@FUZZ
@given(text=csv_text)
def test_post_waypoints_csv_never_500(target, text):
    r = target.http.post("/api/waypoints/parse", content=text.encode("utf-8", "surrogatepass"),
                         headers={"content-type": "text/csv"})  # fmt: skip
    check(target, r)
    if r.status_code == 200:
        assert r.json()["count"] == len(r.json()["points_m"]) >= 2


replay_fields = st.fixed_dictionaries({}, optional={
    "t": st.one_of(numbers, junk), "speed": st.one_of(numbers, junk),
    "playing": st.one_of(st.booleans(), junk), "x": anything,
})  # fmt: skip


@FUZZ
@given(q=st.data())
def test_replay_requests_never_500(target, q):
    names = st.lists(st.one_of(st.sampled_from(target.recordings), bad_names), max_size=3)
    opened = q.draw(
        st.one_of(
            replay_fields.map(dict),
            st.builds(lambda f, n: {**f, "recordings": n}, replay_fields, st.one_of(names, junk)),
        )
    )
    r = target.http.post("/api/replay", content=_dump(opened),
                         headers={"content-type": "application/json"})  # fmt: skip
    check(target, r)
    change = q.draw(replay_fields)
    check(target, target.http.patch("/api/replay", content=_dump(change),
                                    headers={"content-type": "application/json"}))  # fmt: skip
    check(target, target.http.get("/api/replay"))


@FUZZ
@given(q=st.data())
def test_get_trial_by_id_never_500(target, q):
    pool = target.trials + [t + "0" for t in target.trials] + ["t1", "t0-0", "-1", "%"]
    trial_id = q.draw(st.one_of(st.sampled_from(pool), st.text(max_size=30)).map(one_segment))
    check(target, get(target, f"/api/trials/{segment(trial_id)}", q.draw(query())))


experiment_bodies = st.one_of(
    st.fixed_dictionaries(
        {"name": st.one_of(words, st.text(max_size=5)),
         "conditions": st.lists(st.fixed_dictionaries({"trial": trial_bodies(either)}),
                                min_size=1, max_size=4),
         "repeats": st.one_of(st.integers(1, 4), st.integers(1, 4), st.integers(-2, 120),
                              num_text, anything)},
        optional={"order": st.sampled_from(["randomized", "as_listed", "x", 3]),
                  "seed": st.one_of(st.integers(-5, 2**32), anything),
                  "noise": st.one_of(st.sampled_from(["typical", "none", "loud"]), anything),
                  "grid": st.fixed_dictionaries({"paths": st.lists(words, max_size=3)})},
    ),
    anything,
).map(_dump)  # fmt: skip


@FUZZ
@given(body=experiment_bodies)
def test_post_experiment_preview_never_500(target, body):
    """An experiment's preview parses and expands it like a queued one, without running."""
    r = target.http.post("/api/experiments/preview", content=body,
                         headers={"content-type": "application/json"})  # fmt: skip
    check(target, r)
    assert r.status_code in (200, 400, 422), r.text
    event(f"status {r.status_code}")
    if r.status_code == 200:
        p = r.json()
        assert p["runs"] == len(p["order"]) == len(p["conditions"]) * json.loads(body)["repeats"]
