"""The dashboard in a real browser (Playwright driving Debian's chromium) against a real
`vgc serve`: what a researcher does with it, click by click. Screenshots go to
test-artifacts/ (dashboard-*.png).

The tests share one server and one page and run in file order, like one working
session: run a trial, replay it, compare it, stop one in an emergency, tidy up.
"""

from __future__ import annotations

import math
import re
import time
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest

from tests.browser import CHROMIUM, CHROMIUM_ARGS
from tests.server.conftest import Server, start_server, stop_server, wait_status
from tests.waiting import wait_until

ROOT = Path(__file__).resolve().parents[2]
ARTIFACTS = ROOT / "test-artifacts"


@pytest.fixture(scope="module")
def lab(tmp_path_factory) -> Iterator[Server]:
    server = start_server(tmp_path_factory.mktemp("dashboard"))
    yield server
    stop_server(server)


@pytest.fixture(scope="module")
def browser():
    """One chromium for the module (Playwright allows one sync instance at a time)."""
    from playwright.sync_api import sync_playwright

    ARTIFACTS.mkdir(exist_ok=True)
    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        yield b
        b.close()


@pytest.fixture(scope="module")
def browser_page(lab, browser):
    page = browser.new_page(viewport={"width": 1280, "height": 800})
    errors: list[str] = []
    page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto(lab.url + "/")
    page.wait_for_selector("body[data-ready=true]", timeout=30_000)
    page.errors = errors
    yield page
    page.close()


def api(lab: Server) -> httpx.Client:
    return lab.api


def shot(page, name: str) -> Path:
    path = ARTIFACTS / f"dashboard-{name}.png"
    page.screenshot(path=str(path))
    return path


def wait_text(page, selector: str, pattern: str, timeout_s: float = 60) -> str:
    """Wait until the element's text matches (clicks land late while plots redraw, so
    tests wait on state, never on time)."""
    deadline = time.monotonic() + timeout_s
    text = ""
    while time.monotonic() < deadline:
        text = page.locator(selector).inner_text()
        if re.search(pattern, text):
            return text
        page.wait_for_timeout(100)
    raise AssertionError(f"{selector} never matched {pattern!r}; last text {text!r}")


def wait_js(page, expression: str, timeout_s: float) -> None:
    """Wait until a JavaScript expression is true (polled through ``evaluate``: the
    dashboard's CSP forbids the string evaluation ``wait_for_function`` uses)."""
    deadline = time.monotonic() + timeout_s
    while not page.evaluate(expression):
        assert time.monotonic() < deadline, f"never true: {expression}"
        page.wait_for_timeout(100)


def fill_trial(page, path: str, controller: str, duration: float,
               status: str = "Reachable") -> None:  # fmt: skip
    page.select_option("#f-path", path)
    page.check(f"input[name=controller][value={controller}]")
    page.fill("#f-duration", str(duration))
    wait_text(page, "#plan-status", status)


def test_the_form_is_prefilled_with_the_papers_gains_for_each_path(browser_page, lab):
    page = browser_page
    defaults = api(lab).get("/api/defaults").json()["paths"]
    for path, controller in (("line", "pid"), ("circle", "vg"), ("spiral", "pid")):
        page.select_option("#f-path", path)
        page.check(f"input[name=controller][value={controller}]")
        for key, value in defaults[path][controller].items():
            assert float(page.input_value(f"#g-{key}")) == pytest.approx(value), (path, key)
        assert float(page.input_value("#f-duration")) == defaults[path]["duration_s"]


def test_bad_values_are_flagged_before_submit_and_unreachable_paths_explained(browser_page):
    page = browser_page
    page.select_option("#f-path", "circle")
    page.fill("#f-duration", "-1")
    page.wait_for_selector(".field-error")
    assert "at least" in page.locator(".field-error").first.inner_text()
    assert page.get_attribute("#f-duration", "aria-invalid") == "true"
    assert page.is_disabled("#start")
    page.fill("#f-duration", "4")
    page.fill("#f-radius", "300")  # allowed by the form, but the arm cannot reach it
    status = wait_text(page, "#plan-status", "refused|cannot|singular|reach")
    assert "{" not in status and status[0].isupper()  # a sentence, not JSON
    assert page.is_disabled("#start")
    page.fill("#f-radius", "40")
    wait_text(page, "#plan-status", "Reachable")
    assert not page.is_disabled("#start")


def test_a_bad_waypoints_file_gets_its_line_and_a_good_one_a_preview(browser_page, tmp_path):
    page = browser_page
    page.select_option("#f-path", "waypoints")
    bad = tmp_path / "bad.csv"
    bad.write_text("x,y,z\n0.0,0.0,0.85\n0.01,zero,0.85\n")
    page.set_input_files("#f-csv", str(bad))
    text = wait_text(page, "#plan-status", "line 3")
    assert "bad.csv" in text and "numbers" in text
    good = tmp_path / "good.csv"
    good.write_text("x,y,z\n0.0,0.0,0.869\n0.02,0.0,0.866\n0.02,0.02,0.862\n")
    page.set_input_files("#f-csv", str(good))
    wait_text(page, "#plan-status", "Reachable")
    preview = page.evaluate("window.vgc.runView.previewPlot.snapshot()")
    assert len(preview["points"][0]) >= 100  # the planned path, not just the 3 waypoints
    page.set_input_files("#f-csv", [])


def test_run_a_trial_by_clicking_and_watch_it_complete(browser_page, lab):
    page = browser_page
    fill_trial(page, "circle", "pid", 3)
    page.click("#start")
    wait_text(page, "#trial-state", "running", 15)
    # ~30 Hz telemetry reaches the plots (waited for: software WebGL here can be slow)
    wait_js(page, "window.vgc.runView.live.error.snapshot().xs.length >= 20", 10)
    osc = page.evaluate("window.vgc.runView.live.S_osc.snapshot()")
    assert len(osc["xs"]) >= 20 and any(v is not None and math.isfinite(v) for v in osc["ys"][0])
    assert page.locator("#scene-mode").inner_text() == "LIVE"
    shot(page, "run-live")
    wait_text(page, "#trial-state", "completed", 60)
    result = page.locator("#trial-result").inner_text()
    assert "mean S" in result and "m²" in result and ".mcap" in result
    assert "mean S_osc" in result
    trial = api(lab).get("/api/trials").json()[-1]
    assert trial["status"] == "completed" and trial["spec"]["controller"] == "pid"
    assert trial["spec"]["duration_s"] == 3
    assert f"{trial['result']['mean_S']:.3e}".replace("e-0", "e-") in result
    shot(page, "run-done")
    assert page.evaluate("document.documentElement.scrollWidth <= window.innerWidth")


def test_its_recording_is_in_the_table_and_replays_with_a_scrubbable_timeline(browser_page, lab):
    page = browser_page
    name = api(lab).get("/api/trials").json()[-1]["recording"]
    page.click("#tab-recordings")
    row = page.locator(f'#rec-table tbody tr[data-name="{name}"]')
    row.wait_for()
    assert "completed" in row.inner_text() and "PID" in row.inner_text()
    row.locator('[data-act="replay"]').click()
    page.wait_for_selector("#transport:not([hidden])")
    assert page.locator("#scene-mode").inner_text().startswith("REPLAY")
    # Scrub: drag the timeline to 1.5 s; the server-side scene follows.
    page.evaluate(
        "() => { const s = document.getElementById('rp-time'); s.value = 1.5;"
        " s.dispatchEvent(new Event('input')); s.dispatchEvent(new Event('change')); }"
    )
    wait_text(page, "#rp-clock", r"^1\.50 / 3\.00 s")
    deadline = time.monotonic() + 10
    while api(lab).get("/api/replay").json()["t"] != pytest.approx(1.5):
        assert time.monotonic() < deadline
        page.wait_for_timeout(100)
    page.wait_for_timeout(300)
    scene = api(lab).get("/api/scene").json()
    assert "replay" in scene["status"] and "t = 1.50" in scene["status"]
    # Frame by frame: one step on is 10 ms.
    page.locator("#rp-time").blur()
    page.click("#rp-fwd")
    wait_text(page, "#rp-clock", r"^1\.51 ")
    page.keyboard.press("ArrowLeft")
    wait_text(page, "#rp-clock", r"^1\.50 ")
    cursor = page.evaluate("window.vgc.recordingsView.signals.error.snapshot()")
    assert cursor["cursor"] == pytest.approx(1.5)
    # Play at 2x: the clock moves on by itself.
    page.select_option("#rp-speed", "2")
    page.click("#rp-play")
    wait_text(page, "#rp-clock", r"^(2\.[0-9]+|3\.00) ", 10)
    shot(page, "replay")


def test_compare_button_runs_the_other_controller_and_shows_the_reduction(browser_page, lab):
    page = browser_page
    page.click("#tab-run")
    page.wait_for_selector("#compare-other:not([hidden])")
    assert "VG" in page.locator("#compare-other").inner_text()
    page.click("#compare-other")
    wait_text(page, "#trial-state", "running", 15)
    page.wait_for_selector("#panel-compare:not([hidden])", timeout=60_000)
    headline = wait_text(page, "#cmp-headline", "mean S", 30)
    pid, vg = api(lab).get("/api/trials").json()[-2:]
    assert pid["spec"]["controller"] == "pid" and vg["spec"]["controller"] == "vg"
    assert vg["spec"]["path"] == "circle" and vg["spec"]["duration_s"] == 3
    assert vg["result"]["controller"]["gains_from"]["rule"] == "matched"
    numbers = api(lab).get(f"/api/compare?a={pid['recording']}&b={vg['recording']}").json()
    # The figure is the server's readable one (a percentage, or a ratio beyond -100 %).
    assert page.locator("#cmp-reduction").inner_text() == numbers["headline"]["figure"]
    assert numbers["headline"]["caption"] in headline
    if numbers["mean_S_reduction_percent"] >= -100:
        shown = float(re.search(r"([0-9.]+) %", headline).group(1))
        assert shown == pytest.approx(abs(numbers["mean_S_reduction_percent"]), abs=0.05)
    assert numbers["headline_osc"]["sentence"] in page.locator("#cmp-headline-osc").inner_text()
    # Matched gains: like for like, so no stiffness caveat and no control trial offered.
    assert abs(numbers["gain_ratio"]["kp"] - 1) < 0.1
    assert not any("stiffness" in w for w in numbers["warnings"])
    assert page.locator("#cmp-control-line").is_hidden()
    table = page.locator("#cmp-table").inner_text()
    assert f"{numbers['a']['rms_error_m'] * 1000:.3f}" in table
    assert f"{numbers['b']['max_error_m'] * 1000:.3f}" in table
    # Both trials replay together in 3-D: the second as a ghost.
    page.wait_for_selector("#transport:not([hidden])")
    deadline = time.monotonic() + 10
    while not api(lab).get("/api/scene").json()["ghost"]["visible"]:
        assert time.monotonic() < deadline
        page.wait_for_timeout(100)
    assert "2 TRIALS" in page.locator("#scene-mode").inner_text()
    paths = page.evaluate("window.vgc.compareView.figure.paths.snapshot()")
    assert len(paths["points"]) == 3 and all(len(s) > 100 for s in paths["points"])
    # Exports: the figure and the numbers.
    png = api(lab).get(page.get_attribute("#cmp-png", "href"))
    assert png.status_code == 200 and png.content[:4] == b"\x89PNG"
    csv = api(lab).get(page.get_attribute("#cmp-csv", "href")).text
    assert "mean_S_reduction_percent" in csv and pid["recording"] in csv
    page.wait_for_timeout(1500)  # let the scene draw both arms
    shot(page, "compare")
    # Long recording names must not push the scene or the plots out of the window.
    right = page.evaluate(
        "Math.max(...['.stage', '.transport', '#cmp-paths'].map("
        "q => document.querySelector(q).getBoundingClientRect().right))"
    )
    assert right <= 1280


def test_a_paper_gain_comparison_names_its_caveats_and_runs_its_control_trial(browser_page, lab):
    """Issue 13: the paper's VG gains are much stiffer than its PID's on this model; the
    compare view says so and one click runs the PID at VG's mean gains, then compares."""
    page = browser_page
    trials = api(lab).get("/api/trials").json()
    done_pid = [t for t in trials if t["spec"]["controller"] == "pid"
                and t["spec"]["path"] == "circle" and t["status"] == "completed"]  # fmt: skip
    pid = done_pid[0] if done_pid else None
    if pid is None:  # run on its own (-k): no earlier test ran a PID circle here
        body = {"path": {"kind": "circle"}, "controller": "pid", "duration_s": 3}
        pid = wait_status(api(lab), api(lab).post("/api/trials", json=body).json()["id"])
    page.click("#tab-run")
    fill_trial(page, "circle", "vg", 3)
    page.select_option("#f-vg-rule", "paper")
    before = len(api(lab).get("/api/trials").json())
    page.click("#start")
    deadline = time.monotonic() + 15
    while len(trials := api(lab).get("/api/trials").json()) == before:
        assert time.monotonic() < deadline, "Start did not start a trial"
        time.sleep(0.1)
    vg = wait_status(api(lab), trials[-1]["id"])
    wait_text(page, "#trial-state", "completed", 30)
    assert vg["result"]["controller"]["gains_from"]["rule"] == "paper"
    page.click("#tab-compare")
    page.select_option("#cmp-a", pid["recording"])
    page.select_option("#cmp-b", vg["recording"])
    page.click("#cmp-run")
    wait_text(page, "#cmp-warnings", "mostly stiffness", 30)
    numbers = api(lab).get(f"/api/compare?a={pid['recording']}&b={vg['recording']}").json()
    shown = page.locator("#cmp-warnings li").all_inner_texts()
    assert shown == numbers["warnings"] and any("mostly stiffness" in w for w in shown)
    assert numbers["gain_ratio"]["kp"] > 2
    table = page.locator("#cmp-table").inner_text()
    assert f"({numbers['gain_ratio']['kp']:.3g}× A)" in table
    shot(page, "compare-caveats")
    page.click("#cmp-control")  # PID at B's mean gains on B's path, then compared with B
    wait_text(page, "#trial-state", "running|completed", 15)
    deadline = time.monotonic() + 90
    while page.input_value("#cmp-a") == pid["recording"]:
        assert time.monotonic() < deadline, "the control trial's comparison never showed"
        page.wait_for_timeout(200)
    control = api(lab).get("/api/trials").json()[-1]
    assert control["spec"]["controller"] == "pid" and control["status"] == "completed"
    assert control["result"]["kp"]["mean"] == pytest.approx(vg["result"]["kp"]["mean"], rel=1e-6)
    assert page.input_value("#cmp-a") == control["recording"]
    wait_js(
        page,
        "!document.querySelector('#cmp-table').innerText.includes("
        f"'({numbers['gain_ratio']['kp']:.3g}× A)')",
        90,
    )
    like = api(lab).get(f"/api/compare?a={control['recording']}&b={vg['recording']}").json()
    assert not any("stiffness" in w for w in like["warnings"])
    assert page.locator("#cmp-control-line").is_hidden()
    assert page.locator("#cmp-reduction").inner_text() == like["headline"]["figure"]


def test_replay_is_refused_while_a_trial_runs_and_a_trial_ends_a_replay(browser_page, lab):
    page = browser_page
    page.click("#tab-run")
    # Long enough to outlast the clicks below in software WebGL on a slow machine (a
    # 20 s trial ended first there); the next test stops it with the emergency stop.
    fill_trial(page, "circle", "vg", 120)
    page.click("#start")
    wait_text(page, "#trial-state", "running", 15)
    assert page.locator("#scene-mode").inner_text() == "LIVE"  # the trial ended the replay
    assert api(lab).get("/api/replay").json() == {"active": False}
    page.click("#tab-recordings")
    page.locator('#rec-table tbody tr [data-act="replay"]').first.click()
    wait_text(page, "#notice-text", "trial is running")
    assert page.locator("#scene-mode").inner_text() == "LIVE"


def test_emergency_stop_from_the_keyboard_mid_trial_keeps_the_recording(browser_page, lab):
    page = browser_page
    running = api(lab).get("/api/trials").json()[-1]
    assert running["status"] == "running"
    page.keyboard.press("Escape")
    page.click("#tab-run")
    wait_text(page, "#trial-state", "aborted", 15)
    assert "emergency stop" in page.locator("#trial-result").inner_text()
    done = wait_status(api(lab), running["id"])
    assert done["result"]["reason"] == "emergency stop"
    assert done["progress"] < 0.9
    page.click("#tab-recordings")
    row = page.locator(f'#rec-table tbody tr[data-name="{done["recording"]}"]')
    row.wait_for()
    assert "aborted" in row.inner_text() and "incomplete" in row.get_attribute("class")
    shot(page, "estop")


def test_an_emergency_stop_whose_answer_never_comes_is_pressed_again(browser_page, lab):
    """The first stop request is swallowed (a lost connection: the page never hears
    back); the dashboard abandons it after a second and presses again, and that one
    stops the trial."""
    page = browser_page
    # Unrecorded, so the recordings table of the next test is as the earlier ones left it.
    trial = api(lab).post("/api/trials", json={"duration_s": 60, "record": False}).json()
    swallowed: list = []

    def lose_the_first(route) -> None:
        if not swallowed:
            swallowed.append(route)  # never answered: the request hangs like a lost one
        else:
            route.continue_()

    page.route("**/api/estop", lose_the_first)
    try:
        page.click("#estop")
        wait_text(page, "#notice-text", "answered on try 2", 15)
        shot(page, "estop-retried")
    finally:
        page.unroute("**/api/estop")
    assert len(swallowed) == 1
    done = wait_status(api(lab), trial["id"])
    assert done["status"] == "aborted" and done["result"]["reason"] == "emergency stop"


def test_the_table_sorts_filters_and_deletes_only_after_confirmation(browser_page, lab):
    page = browser_page
    page.click("#tab-recordings")
    page.wait_for_selector("#rec-table tbody tr")
    # The earlier tests recorded: PID, VG matched to it, VG at the paper's gains, its
    # control PID, and the VG trial the emergency stop ended.
    listed = api(lab).get("/api/recordings").json()
    assert page.locator("#rec-table tbody tr").count() == len(listed) == 5
    page.select_option("#rec-controller", "vg")
    vg = [r for r in listed if r["controller"] == "vg"]
    assert page.locator("#rec-table tbody tr").count() == len(vg) == 3
    page.select_option("#rec-controller", "")
    page.click('#rec-table th[data-key="duration_s"]')
    durations = page.locator("#rec-table tbody td:nth-child(4)").all_inner_texts()
    assert durations == sorted(durations, key=float)
    victim = api(lab).get("/api/recordings").json()[0]["name"]
    row = page.locator(f'#rec-table tbody tr[data-name="{victim}"]')
    page.once("dialog", lambda d: d.dismiss())
    row.locator('[data-act="delete"]').click()
    page.wait_for_timeout(500)
    assert row.count() == 1 and (lab.recordings / victim).exists()
    page.once("dialog", lambda d: d.accept())
    row.locator('[data-act="delete"]').click()
    row.wait_for(state="detached")
    assert not (lab.recordings / victim).exists()


def test_an_experiment_is_built_previewed_run_and_judged_from_its_tab(browser_page, lab):
    page = browser_page
    page.click("#tab-experiments")
    page.fill("#exp-name", "dashboard grid")
    for value in ("line", "circle"):
        page.uncheck(f'#exp-form input[name="exp-path"][value="{value}"]')
    page.check('#exp-form input[name="exp-path"][value="step"]')
    page.fill("#exp-duration", "0.5")
    page.fill("#exp-repeats", "3")
    wait_text(page, "#exp-preview", r"^6 trials \(2 conditions × 3 repeats\).*1 PID/VG comparison")
    page.fill("#exp-repeats", "0")  # a bad value: the server's sentence, and no start
    wait_text(page, "#exp-preview", "(?i)^repeats = 0 is not allowed")
    assert page.locator("#exp-start").is_disabled()
    page.fill("#exp-repeats", "3")
    wait_text(page, "#exp-preview", "^6 trials")
    page.click("#exp-start")
    wait_text(page, "#exp-status", "running|completed", 30)
    shot(page, "experiment-running")
    wait_text(page, "#exp-status", "completed", 120)
    wait_text(page, "#exp-progress-text", "^6 of 6 trials")
    rows = page.locator("#exp-table tbody tr")
    assert rows.count() == 2
    assert rows.nth(0).locator("td").nth(0).inner_text() == "PID step matched"
    assert re.fullmatch(r"3", rows.nth(1).locator("td").nth(1).inner_text())
    cell = rows.nth(0).locator("td").nth(2).inner_text()
    shown = [float(x) for x in re.findall(r"[-\d.]+e[-+]?\d+|[-\d.]+", cell)]
    stat = api(lab).get("/api/experiments").json()[-1]["id"]
    stat = api(lab).get(f"/api/experiments/{stat}").json()["summary"]["conditions"][0]["mean_S"]
    assert shown == pytest.approx([stat["mean"], *stat["ci95"]], rel=5e-3)  # mean [low, high]
    verdict = page.locator("#exp-verdicts li").inner_text()
    assert verdict.startswith("VG step matched vs PID step matched: ")
    assert re.search(r"VG lower|VG higher|no difference resolved", verdict)
    wait_until(lambda: page.eval_on_selector("#exp-figure", "img => img.naturalWidth") > 0, 30,
               "the experiment's figure loading")  # fmt: skip
    e = api(lab).get("/api/experiments").json()[-1]
    assert page.get_attribute("#exp-csv", "href") == f"/api/experiments/{e['id']}/results.csv"
    assert e["status"] == "completed" and e["name"] == "dashboard grid"
    page.locator("#exp-figure").scroll_into_view_if_needed()
    shot(page, "experiment-done")
    assert page.locator("#exp-resume").is_disabled() and page.locator("#exp-pause").is_disabled()
    # It opens again from the list of past experiments.
    page.select_option("#exp-list", "")
    page.select_option("#exp-list", e["id"])
    wait_text(page, "#exp-title", re.escape(e["id"]))


def test_a_tune_job_from_the_experiments_tab_fills_the_run_form(browser_page, lab):
    page = browser_page
    page.click("#tab-experiments")
    page.click("#tune-box summary")
    page.select_option("#tune-path", "step")
    page.select_option("#tune-controller", "vg")
    page.fill("#tune-budget", "48")
    page.click("#tune-start")
    wait_text(page, "#tune-status", "^completed", 120)
    job = api(lab).get("/api/tune").json()[-1]
    gains = job["results"]["vg"]["gains"]
    assert page.locator("#tune-results li").count() == 1
    assert page.is_checked('#exp-presets input[value^="tuned VG step"]')  # a ready preset
    shot(page, "tune-done")
    page.click('#tune-results [data-use="vg"]')
    assert page.get_attribute("#tab-run", "aria-selected") == "true"
    assert page.input_value("#f-path") == "step" and page.input_value("#f-vg-rule") == "explicit"
    for key in ("k1", "ki", "k2"):
        assert float(page.input_value(f"#g-{key}")) == pytest.approx(gains[key], rel=1e-5)
    page.click("#tab-experiments")
    page.uncheck('#exp-presets input[value^="tuned VG step"]')  # the next tests' grid is theirs


def test_notes_and_tags_are_edited_in_place_and_filter_the_table(browser_page, lab):
    page = browser_page
    page.click("#tab-recordings")
    page.wait_for_selector("#rec-table tbody tr")
    first = page.locator("#rec-table tbody tr").first
    name = first.get_attribute("data-name")
    first.locator('[data-act="edit"]').click()
    page.fill("#rec-notes-edit", "tip marker re-glued before this one")
    page.fill("#rec-tags-edit", "day 2, checked")
    page.click("#rec-edit-save")
    wait_text(page, "#notice-text", "Saved the notes and tags")
    row = next(r for r in api(lab).get("/api/recordings").json() if r["name"] == name)
    assert row["notes"] == "tip marker re-glued before this one"
    assert row["tags"] == ["day 2", "checked"]
    page.select_option("#rec-tag", "day 2")
    assert page.locator("#rec-table tbody tr").count() == 1
    assert page.locator("#rec-table tbody tr .tag").all_inner_texts() == ["day 2", "checked"]
    shot(page, "recordings-tagged")
    page.select_option("#rec-tag", "")
    page.fill("#rec-search", "RE-GLUED")  # the search reads the notes too
    assert page.locator("#rec-table tbody tr").count() == 1
    page.fill("#rec-search", "")
    page.locator(f'#rec-table tbody tr[data-name="{name}"] [data-act="edit"]').click()
    page.fill("#rec-tags-edit", "no;semicolons")
    page.click("#rec-edit-save")
    wait_text(page, "#notice-text", "(?i)tags")  # the server's sentence, nothing saved
    assert next(r for r in api(lab).get("/api/recordings").json()
                if r["name"] == name)["tags"] == ["day 2", "checked"]  # fmt: skip
    page.click("#rec-edit-cancel")


def test_no_console_errors_and_the_layout_holds_at_1920(browser_page):
    page = browser_page
    page.set_viewport_size({"width": 1920, "height": 1080})
    page.click("#tab-compare")
    page.wait_for_timeout(800)
    shot(page, "compare-1920")
    page.click("#tab-run")
    page.wait_for_timeout(500)
    shot(page, "run-1920")
    # Nothing overflows the window sideways.
    assert page.evaluate("document.documentElement.scrollWidth <= window.innerWidth")
    # The emergency stop is reachable from the keyboard.
    for _ in range(8):
        page.keyboard.press("Tab")
        if page.evaluate("document.activeElement.id") == "estop":
            break
    assert page.evaluate("document.activeElement.id") == "estop"
    # The only console lines allowed are the browser's own notes of the 4xx answers that
    # the bad-input tests asked for (422 refused input, 409 replay during a trial).
    unexpected = [e for e in page.errors
                  if not re.search(r"Failed to load resource.*status of (422|409)", e)]  # fmt: skip
    assert unexpected == [], unexpected


def test_a_server_with_a_token_asks_for_it_once_and_then_runs_the_trial(browser, tmp_path):
    server = start_server(tmp_path, env={"VGC_TOKEN": "lab-token-1234"})
    page = browser.new_page(viewport={"width": 1280, "height": 800})
    try:
        page.goto(server.url + "/")
        page.wait_for_selector("body[data-ready=true]", timeout=30_000)
        # Even the preview needs the token: the form says so and leaves Start enabled.
        fill_trial(page, "circle", "vg", 1, status="needs this server's token")
        asked: list[str] = []

        def answer(dialog) -> None:
            asked.append(dialog.message)
            dialog.accept("lab-token-1234")

        page.once("dialog", answer)
        page.click("#start")
        wait_text(page, "#notice-text", "Token saved")
        assert asked and "token" in asked[0].lower()
        wait_text(page, "#plan-status", "Reachable")  # the preview ran again, with it
        assert server.api.get("/api/trials").json() == []  # refused without it
        page.click("#start")
        try:
            wait_text(page, "#trial-state", "completed", 90)
        except AssertionError as err:  # say whether the server or the page lagged
            trials = server.api.get("/api/trials").json()
            raise AssertionError(
                f"{err}; the server's trials: {[(t['id'], t['status']) for t in trials]}"
            ) from None
    finally:
        page.close()
        stop_server(server)
