"""The therapist console in a real browser (Debian's headless Chromium driven by Playwright):
a live R1 section started, watched, steered, paused and stopped from the page, seen from a
second page, the programme replay with Table 3, and bad input from the page and the HTTP API.
Screenshots go to the test's directory (docs/console.md shows two)."""

import collections
import json
import os
import re
import shutil
import subprocess
import sys
import threading
import time
import urllib.error
import urllib.request
from pathlib import Path

import pytest

from studies.console.server import resolve_under
from studies.console.session import ConsoleError

ROOT = Path(__file__).resolve().parent.parent
CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync"]
SHOTS = Path(os.environ.get("CONSOLE_SCREENSHOTS", ""))

pytestmark = pytest.mark.skipif(not Path(CHROMIUM).exists(), reason="needs Debian's chromium (.ci/run installs it)")


def start_console(*options) -> tuple[subprocess.Popen, str]:
    """``rehab-cosim console --port 0 OPTIONS`` as a user runs it: (process, url). Its output
    is read on a thread from then on: a pipe nobody reads fills with the server's request
    log (64 KB) and then blocks the server, which then cannot even stop."""
    process = subprocess.Popen([sys.executable, "-m", "cosim", "console", "--port", "0", *options],
                               stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=ROOT)
    line = process.stdout.readline()
    match = re.search(r"(http://127\.0\.0\.1:\d+/)", line)
    assert match, line
    threading.Thread(target=collections.deque, args=(process.stdout, 200), daemon=True).start()
    return process, match.group(1)


@pytest.fixture(scope="module")
def console(tmp_path_factory):
    """The console as a user runs it, at half real time (R1's section lasts 130 s: on a loaded
    machine the live test's steps take a minute or more before it pauses); yields (url, out_dir)."""
    out = tmp_path_factory.mktemp("console")
    process, url = start_console("--out", str(out), "--realtime", "0.5")
    yield url, out
    process.terminate()
    assert process.wait(30) == 0


def api(url, path, body=None, headers=None):
    """A request to the console's API as its own pages make it (JSON body, same origin)."""
    data = None if body is None else (body if isinstance(body, bytes) else json.dumps(body).encode())
    base, _, query = url.partition("?")
    headers = {"Content-Type": "application/json", **(headers or {})}
    request = urllib.request.Request(base + "api/" + path + (("&" if "?" in path else "?") + query if query else ""),
                                     data=data, method="GET" if body is None else "POST", headers=headers)
    try:
        with urllib.request.urlopen(request) as reply:
            return reply.status, json.loads(reply.read())
    except urllib.error.HTTPError as error:
        return error.code, json.loads(error.read())


def wait_for(condition, timeout, what):
    """Poll ``condition`` until it holds; fail after ``timeout`` s saying ``what`` (a text, or
    a function giving one then)."""
    start = time.monotonic()
    while not condition():
        assert time.monotonic() - start < timeout, f"timed out waiting for {what() if callable(what) else what}"
        time.sleep(0.2)


@pytest.fixture(scope="module")
def browser():
    playwright = pytest.importorskip("playwright.sync_api").sync_playwright().start()
    chromium = playwright.chromium.launch(executable_path=CHROMIUM, args=FLAGS)
    yield chromium
    chromium.close()
    playwright.stop()


def open_page(browser, url):
    page = browser.new_page(viewport={"width": 1600, "height": 900})
    page.set_default_timeout(120_000)  # (a loaded machine: the page gets a frame seconds apart)
    page.goto(url)
    page.wait_for_function("() => window.Bokeh && Bokeh.documents.length > 0 && "
                           "Bokeh.documents[0].get_model_by_name('traces') != null", timeout=60000)
    return page


def points(page) -> int:
    return page.evaluate("() => Bokeh.documents[0].get_model_by_name('traces').data.t.length")


def shot(page, name, tmp_path):
    path = (SHOTS if SHOTS.name else tmp_path) / name
    page.screenshot(path=str(path))
    return path


def test_a_live_section_from_the_page(console, browser, tmp_path):
    url, out = console
    page = open_page(browser, url)
    page.locator("select").nth(0).select_option("R1")
    page.get_by_role("button", name="Start").click()
    wait_for(lambda: api(url, "status")[1]["state"] == "running", 180, "the section to run")
    wait_for(lambda: points(page) > 0, 60, "the first points")
    before = points(page)
    wait_for(lambda: points(page) > before, 60, "the plots to grow as the section runs")

    # The therapist changes the resistance from the page: the co-simulation's own recorded
    # command (the Therapist block's output) follows within 0.1 s of simulated time.
    page.locator("input").first.fill("8.5")
    page.get_by_role("button", name="Set resistance").click()
    wait_for(lambda: api(url, "status")[1]["resistance_changes"], 60, "the change")
    change = api(url, "status")[1]["resistance_changes"][-1]
    assert change["value_N"] == 8.5
    wait_for(lambda: api(url, "traces?since=0")[1]["t"][-1] > change["requested_at_s"] + 0.1, 60,
             "0.1 s of simulated time after the change")
    traces = api(url, "traces?since=0")[1]
    after = [(t, f[0]) for t, f in zip(traces["t"], traces["f_cmd"]) if t > change["requested_at_s"]]
    first = next(t for t, f in after if f == 8.5)
    assert first - change["requested_at_s"] <= 0.1
    assert all(f == 8.5 for t, f in after if t >= first)

    # Refused on the page with the reason; nothing changes.
    page.locator("input").first.fill("-3")
    page.get_by_role("button", name="Set resistance").click()
    page.get_by_text("Refused: the resistance cannot be negative").wait_for()
    for text, reason in (("lots", "must be a number of newtons"), ("1e9", "above what the WAM can render")):
        page.locator("input").first.fill(text)
        page.get_by_role("button", name="Set resistance").click()
        page.get_by_text("Refused: ").filter(has_text=reason).wait_for()
    assert api(url, "status")[1]["therapist_resistance_N"] == 8.5
    wait_for(lambda: page.evaluate("() => Bokeh.documents[0].get_model_by_name('traces').data.f_cmd.includes(8.5)"),
             60, "the change in the plots")
    shot(page, "console_live.png", tmp_path)

    # A second page sees the same run.
    other = open_page(browser, url)
    wait_for(lambda: points(other) > 0, 60, "the second page's points")
    status_text = other.evaluate("() => Bokeh.documents[0].get_model_by_name('status').text")
    assert "<b>running</b>" in status_text and "therapist's 8.5 N" in status_text

    page.get_by_role("button", name="Pause").click()
    wait_for(lambda: api(url, "status")[1]["state"] == "paused", 60,
             lambda: f"the pause (the console says {api(url, 'status')[1]['message']!r})")
    seen = [points(page)]  # what was simulated before the pause reaches the page: then no more
    wait_for(lambda: seen.append(points(page)) or seen[-3:] == [seen[-1]] * 3, 60, "the page to catch up")
    paused = points(page), api(url, "status")[1]["samples"]
    time.sleep(1.5)
    assert (points(page), api(url, "status")[1]["samples"]) == paused  # no growth while paused
    other.close()  # closing a tab does not stop the run
    page.get_by_role("button", name="Resume").click()
    wait_for(lambda: api(url, "status")[1]["samples"] > paused[1], 60, "the run to go on")
    page.get_by_role("button", name="Stop").click()
    wait_for(lambda: api(url, "status")[1]["state"] == "stopped", 60, "the stop")
    assert not list(out.glob("section_*"))  # an unfinished section is not saved
    page.close()


def test_the_page_fits_a_laptop_shows_axes_when_idle_and_sets_the_cycles(browser, tmp_path):
    """The page was 1570 px wide (plots cut at 1400), idle plots had no axes (Bokeh draws none
    without data or fixed ranges), and the cycles could be set only through the API."""
    process, url = start_console("--out", str(tmp_path), "--realtime", "0.5")
    try:
        _fits_and_sets_the_cycles(browser, url)
    finally:
        process.terminate()
        process.wait(30)


def _fits_and_sets_the_cycles(browser, url):
    page = browser.new_page(viewport={"width": 1366, "height": 768})
    page.goto(url)
    page.get_by_text("Virtual patient").wait_for()
    assert page.evaluate("() => document.documentElement.scrollWidth") <= 1366
    idle = page.evaluate("() => { const r = Bokeh.documents[0].get_model_by_name('speed-plot').x_range;"
                         " return [r.start, r.end]; }")
    assert idle == [0, 30]
    page.locator("select").nth(2).select_option("2")
    page.get_by_role("button", name="Start").click()
    wait_for(lambda: api(url, "status")[1]["state"] in ("preparing", "running"), 60, "the start")
    assert api(url, "status")[1]["cycles"] == 2
    page.get_by_role("button", name="Stop").click()
    wait_for(lambda: api(url, "status")[1]["state"] in ("stopped", "finished"), 120, "the stop")
    page.close()


def test_the_programme_replay_renders_table_3(browser, tmp_path):
    process, url = start_console("--out", str(tmp_path), "--replay", str(ROOT / "docs" / "results" / "wam-programme"))
    try:
        page = browser.new_page(viewport={"width": 1400, "height": 900})
        page.goto(url + "replay")
        table = page.locator("#table3")
        table.wait_for(timeout=60000)
        text = table.inner_text()
        for patient in ("R1", "R2", "R3", "R4"):
            assert patient in text
        assert "max force N" in text and text.count("hierarchical") == 12
        figures = ("() => { const found = []; const walk = root => root.querySelectorAll('*').forEach(e => {"
                   " if (e.tagName === 'IMG' && e.complete && e.naturalWidth > 0) found.push(e);"
                   " if (e.shadowRoot) walk(e.shadowRoot); }); walk(document); return found.length; }")
        pngs = len(list((ROOT / "docs" / "results" / "wam-programme").glob("*.png")))
        wait_for(lambda: page.evaluate(figures) == pngs, 60, "the programme's figures")
        shot(page, "console_replay.png", tmp_path)
        with urllib.request.urlopen(url + "api/replay/table3.md") as reply:
            assert reply.read().decode().startswith("| patient | controller |")
        page.close()
    finally:
        process.terminate()
        process.wait(30)


def test_bad_requests_are_refused_and_change_nothing(console):
    url, _ = console
    before = api(url, "status")[1]
    bad = [("start", {"patient": "R9", "controller": "constant"}, "unknown patient"),
           ("start", {"patient": 1, "controller": "constant"}, "unknown patient"),
           ("start", {"controller": "constant"}, "needs patient and controller"),
           ("start", {"patient": "R1", "controller": "fixed"}, "needs its value"),
           ("start", {"patient": "R1", "controller": "fixed", "resistance": 1e308}, "above what the WAM"),
           ("start", {"patient": "R1", "controller": "fixed", "resistance": "ten"}, "must be a number"),
           ("start", {"patient": "R1", "controller": "magic"}, "unknown controller"),
           ("start", {"patient": "R1", "controller": "constant", "cycles": 1e9}, "cycles must be"),
           ("start", {"patient": "R1", "controller": "constant", "speed": 2}, "unknown field"),
           ("start", b"{not json", "not JSON"),
           ("start", b"[1, 2]", "must be a JSON object"),
           ("start", b"[" * 100_000 + b"]" * 100_000, "nests too deeply"),
           ("start", {"patient": "R1", "controller": "fixed", "resistance": 10 ** 400}, "far above"),
           ("resistance", {"value": 5}, "no section is running"),
           ("resistance", {}, "needs value"),
           ("pause", {}, "cannot pause")]
    for path, body, message in bad:
        status, reply = api(url, path, body)
        assert status == 400 and message in reply["error"], (path, body, reply)
    for path in ("replay/../../etc/passwd", "replay/%2e%2e/%2e%2e/etc/passwd", "replay//etc/passwd",
                 "traces?since=-1", "traces?since=x", "nothing"):
        status, reply = api(url, path)
        assert status == 400 and reply["error"], (path, reply)
    after = api(url, "status")[1]
    assert {k: after[k] for k in ("state", "patient", "samples", "resistance_changes")} == \
        {k: before[k] for k in ("state", "patient", "samples", "resistance_changes")}


def test_requests_from_another_site_or_host_are_refused(console):
    """CSRF and DNS rebinding, by plain HTTP: a text/plain or form POST from another origin,
    a POST without a JSON body, a foreign Host: 403, and nothing starts."""
    url, _ = console
    before = api(url, "status")[1]["state"]
    port = url.rstrip("/").rsplit(":", 1)[1]
    start = json.dumps({"patient": "R1", "controller": "constant", "cycles": 1}).encode()
    for headers in ({"Origin": "https://evil.example", "Content-Type": "text/plain"},
                    {"Origin": "https://evil.example"},
                    {"Content-Type": "text/plain"},
                    {"Content-Type": "application/x-www-form-urlencoded"},
                    {"Host": f"evil.example:{port}"}):
        status, reply = api(url, "start", start, headers)
        assert status == 403 and reply["error"].startswith("refused"), (headers, reply)
    for path in ("status", "traces", "replay/summary.json"):
        status, reply = api(url, path, headers={"Host": f"evil.example:{port}"})
        assert status == 403 and "Host" in reply["error"], (path, reply)
    page = urllib.request.Request(url, headers={"Host": f"evil.example:{port}"})
    with pytest.raises(urllib.error.HTTPError) as refused:
        urllib.request.urlopen(page)
    assert refused.value.code == 403
    assert api(url, "status")[1]["state"] == before


def test_a_foreign_page_in_the_browser_cannot_start_a_section(browser, tmp_path):
    """The CSRF attempt as a browser makes it: a page of another origin posts text/plain
    (a "simple" request, sent without asking first) to an idle console's API."""
    import http.server

    process, url = start_console("--out", str(tmp_path / "out"))
    (tmp_path / "index.html").write_text("<html><body>evil</body></html>")
    handler = lambda *a: http.server.SimpleHTTPRequestHandler(*a, directory=str(tmp_path))
    evil = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    threading.Thread(target=evil.serve_forever, daemon=True).start()
    try:
        page = browser.new_page()
        page.goto(f"http://127.0.0.1:{evil.server_port}/index.html")
        sent = page.evaluate("""async (api) => {
            await fetch(api + "api/start", {method: "POST", mode: "no-cors",
                headers: {"Content-Type": "text/plain"},
                body: JSON.stringify({patient: "R1", controller: "constant", cycles: 1})});
            return true; }""", url)
        assert sent
        page.close()
        assert api(url, "status")[1]["state"] == "idle"
    finally:
        evil.shutdown()
        process.terminate()
        process.wait(30)


def test_beyond_loopback_the_console_needs_its_token(tmp_path):
    """Bound to every interface: the URL carries a token; without it every request is 403,
    with it (query or the cookie the first page sets) the console answers."""
    process = subprocess.Popen([sys.executable, "-m", "cosim", "console", "--host", "0.0.0.0", "--port", "0",
                                "--out", str(tmp_path)], stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
                               text=True, cwd=ROOT)
    try:
        match = re.search(r"http://0\.0\.0\.0:(\d+)/\?token=([\w-]+)", process.stdout.readline())
        assert match
        port, token = match.groups()
        local = f"http://127.0.0.1:{port}/"
        assert api(local, "status")[0] == 403
        assert api(local + "?token=wrong", "status")[0] == 403
        assert api(local + f"?token={token}", "status")[0] == 200
        with pytest.raises(urllib.error.HTTPError) as refused:
            urllib.request.urlopen(local)
        assert refused.value.code == 403
        with urllib.request.urlopen(local + f"?token={token}") as reply:
            assert reply.status == 200 and f"rehab_console_token={token}" in reply.headers["Set-Cookie"]
    finally:
        process.terminate()
        process.wait(30)


def test_replay_paths_stay_under_their_directory(tmp_path):
    (tmp_path / "inside.json").write_text("{}")
    (tmp_path / "sub").mkdir()
    outside = tmp_path.parent / f"{tmp_path.name}-outside.txt"
    outside.write_text("secret")
    (tmp_path / "sub" / "link").symlink_to(outside)
    assert resolve_under(tmp_path, "inside.json") == (tmp_path / "inside.json").resolve()
    for bad in ("../x", "sub/../../x", "/etc/passwd", "sub/link", "", "missing.json", "a\x00b"):
        with pytest.raises(ConsoleError):
            resolve_under(tmp_path, bad)


def test_a_finished_section_is_saved_and_stopping_the_server_keeps_it(tmp_path):
    """Through the API at ten times real time: one finished section written whole; the
    server stopped during the next: it exits cleanly, the first stays, the second is not saved."""
    process, url = start_console("--out", str(tmp_path), "--realtime", "10")
    try:
        status, reply = api(url, "start", {"patient": "R2", "controller": "fixed", "resistance": 4.0, "cycles": 1})
        assert status == 200, reply
        wait_for(lambda: api(url, "status")[1]["state"] == "finished", 180, "the section to finish")
        saved = json.loads((tmp_path / "section_001" / "summary.json").read_text())
        assert saved["config"]["patient"] == "R2" and saved["config"]["resistance"] == 4.0
        assert len(saved["reaches"]) == 2 and saved["realtime"]["factor"] == 10.0
        import numpy as np

        with np.load(tmp_path / "section_001" / "traces.npz") as traces:
            assert np.all(traces["therapist.f"] == 4.0) and len(traces["time"]) > 100
        assert api(url, "start", {"patient": "R2", "controller": "constant", "cycles": 15})[0] == 200
        wait_for(lambda: api(url, "status")[1]["state"] == "running", 60, "the second section")
    finally:
        process.terminate()
        assert process.wait(30) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["section_001"]


def test_another_host_than_loopback_is_warned_about(tmp_path):
    process = subprocess.Popen([sys.executable, "-m", "cosim", "console", "--host", "0.0.0.0", "--port", "0",
                                "--out", str(tmp_path)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                               text=True, cwd=ROOT)
    try:
        assert "http://0.0.0.0:" in process.stdout.readline()
    finally:
        process.terminate()
        process.wait(30)
    assert "warning: serving on 0.0.0.0" in process.stderr.read()


def test_the_replay_shows_a_programme_section_by_section(browser, tmp_path):
    """A programme's directory (the layout `study wam-programme` writes: PATIENT/CONTROLLER/
    section_NNN.json): one row per section, and the course over sections plotted."""
    from studies.wam_patients import PATIENTS

    programme = tmp_path / "R3" / "hierarchical"
    programme.mkdir(parents=True)
    for index, (resistance, speed, decision) in enumerate([(5.4, 8.1, "quiet"), (5.9, 8.6, "fired")], 1):
        (programme / f"section_{index:03d}.json").write_text(json.dumps({
            "index": index, "day": 1, "resistance_N": resistance, "vbar_cm_s": speed, "S_m_mean": 800.0,
            "patient_state": PATIENTS["R3"].describe(),
            "trigger_events": [{"time": 20.0, "window": 2, "db": 1.0, "dk": 2.0, "decision": decision}]}))
    process, url = start_console("--out", str(tmp_path / "out"), "--replay", str(tmp_path))
    try:
        page = browser.new_page()
        page.goto(url + "replay")
        page.get_by_text("R3 hierarchical").first.wait_for(timeout=60000)
        text = page.locator("table").first.inner_text()
        assert "5.9" in text and "fired" in text and "9.0" in text  # resistance, trigger, strength
        course = page.evaluate("() => Bokeh.documents[0].get_model_by_name('programme-course').data.resistance")
        assert course == [5.4, 5.9]
        page.close()
    finally:
        process.terminate()
        process.wait(30)
