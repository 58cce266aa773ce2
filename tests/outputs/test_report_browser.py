"""report.html in a real browser: Playwright driving headless Chromium (Debian's ``chromium``
package; Playwright's own browser download is not needed). The page loads from file:// with
no console error and no request; play advances the clock; scrubbing puts the agents where
trajectory.npz says (the page's state and the canvas pixels); screenshots differ; hovering
shows an agent's state; links are coloured up/down; the comparison table sorts; a 1,100-agent
run opens in under 2 s.

Chromium is found as ``$REFORMATION_CHROMIUM`` or ``chromium`` on the PATH. Without it these
tests fail (``apt-get install chromium``), unless ``REFORMATION_SKIP_BROWSER=1`` skips them.
"""

from __future__ import annotations

import io
import os
import re
import shutil
import time

import numpy as np
import pytest

from outputs.test_report import PAGE_LIMIT, compare_folder, hand_trajectory, run_folder
from reformation.cli.main import main
from reformation.sim.trajectory import Trajectory

INSTALL = ("apt-get install chromium (Debian's package; .ci/run installs it), or set REFORMATION_CHROMIUM to a "
           "Chromium or Chrome binary; REFORMATION_SKIP_BROWSER=1 skips these tests")
OPEN_LIMIT_S = 2.0
BLUE, GREEN, RED, ORANGE = (31, 119, 180), (44, 160, 44), (214, 39, 40), (255, 127, 14)
READY = "window.reformationReport && window.reformationReport.ready"
PLAYER = "window.reformationReport.active"


def chromium() -> str:
    """The browser: ``$REFORMATION_CHROMIUM``, else ``chromium`` on the PATH; the test fails without one."""
    given = os.environ.get("REFORMATION_CHROMIUM")
    path = given or shutil.which("chromium") or shutil.which("chromium-browser")
    if not path or not os.path.isfile(path):
        found = f"REFORMATION_CHROMIUM={given!r} is not a file" if given else "no chromium on the PATH"
        pytest.fail(f"the browser tests need Chromium ({found}): {INSTALL}", pytrace=False)
    return path


def test_a_missing_browser_fails_with_how_to_install_it(monkeypatch):
    monkeypatch.setenv("REFORMATION_CHROMIUM", "/nonexistent/chromium")
    with pytest.raises(pytest.fail.Exception, match="apt-get install chromium") as failed:
        chromium()
    assert "'/nonexistent/chromium' is not a file" in str(failed.value)


@pytest.fixture(scope="module")
def browser():
    if os.environ.get("REFORMATION_SKIP_BROWSER") == "1":
        pytest.skip("REFORMATION_SKIP_BROWSER=1")
    path = chromium()
    from playwright.sync_api import sync_playwright

    with sync_playwright() as pw:
        b = pw.chromium.launch(executable_path=path, args=["--no-sandbox", "--disable-gpu"])
        yield b
        b.close()


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    """A 20 s paper-linear run, a comparison, and the report of both."""
    base = tmp_path_factory.mktemp("browser")
    run, cmp = run_folder(base / "run"), compare_folder(base / "cmp")
    out = base / "report.html"
    assert main(["report", str(run), str(cmp), "--out", str(out)]) == 0
    return out, run, cmp


class Page:
    """A page of ``browser`` opened on ``path`` from file://, recording console errors and requests."""

    def __init__(self, browser, path, *, width=1100, height=900):
        self.context = browser.new_context(viewport={"width": width, "height": height}, device_scale_factor=1)
        self.page = self.context.new_page()
        self.errors, self.requests = [], []
        self.page.on("console", lambda m: self.errors.append(f"console.{m.type}: {m.text}") if m.type in
                     ("error", "warning") else None)
        self.page.on("pageerror", lambda e: self.errors.append(f"page error: {e}"))
        self.page.on("request", lambda r: self.requests.append(r.url))
        self.url = path.resolve().as_uri()
        t0 = time.perf_counter()
        self.page.goto(self.url)
        self.page.wait_for_function(READY, timeout=20_000)
        self.open_s = time.perf_counter() - t0

    def js(self, expr, arg=None):
        return self.page.evaluate(expr, arg)

    def pixels(self, points) -> list:
        """The CSS pixels (column, row) of the canvas where the page draws the points (x, y) in m."""
        return self.js(f"(pts) => pts.map(([x, y]) => {PLAYER}.toCss(x, y))", np.asarray(points, float).tolist())

    def canvas_image(self):
        from PIL import Image

        return np.asarray(Image.open(io.BytesIO(self.page.locator("section:not([hidden]) canvas.view").screenshot()))
                          .convert("RGB"))

    def close(self):
        self.context.close()


@pytest.fixture
def page(browser, report):
    p = Page(browser, report[0])
    yield p
    p.close()


def near(img, xy, colour, radius=2, tol=60):
    """Some pixel within ``radius`` of the CSS point ``xy`` (column, row) has ``colour``."""
    c, r = int(round(xy[0])), int(round(xy[1]))
    patch = img[max(r - radius, 0): r + radius + 1, max(c - radius, 0): c + radius + 1].reshape(-1, 3).astype(int)
    return bool((np.abs(patch - np.array(colour)).sum(axis=1) < tol).any())


def test_the_page_loads_from_file_with_no_console_error_and_no_request(page):
    assert page.url.startswith("file://")
    assert page.errors == [] and page.js("window.reformationReport.errors") == []
    assert page.requests == [page.url]                   # the page itself; its figures are data: URIs
    assert page.js("document.querySelectorAll('section.report-section').length") == 2
    assert page.js("Array.from(document.images).every(i => i.complete && i.naturalWidth > 0)")
    page.page.click("button.tab[data-section='1']")      # the comparison's tab: still nothing fetched
    assert page.requests == [page.url] and page.errors == []


def test_play_advances_the_clock_and_the_keyboard_drives_it(page):
    p = page.page
    assert page.js(f"{PLAYER}.time()") == 0.0
    p.click("button.play")
    p.wait_for_timeout(600)
    assert page.js(f"{PLAYER}.playing") and p.locator("button.play").get_attribute("aria-label") == "pause"
    p.click("button.play")
    t = page.js(f"{PLAYER}.time()")
    assert 0.2 < t < 5.0, t                               # 1x for a 20 s run: about 0.6 s of run time
    assert p.locator(".clock").first.inner_text() == f"t = {t:.2f} s"
    p.wait_for_timeout(200)
    assert page.js(f"{PLAYER}.time()") == t              # paused: the clock stays
    p.locator("body").press("Home")
    assert page.js(f"{PLAYER}.frame") == 0
    p.keyboard.press("ArrowRight")
    p.keyboard.press("Shift+ArrowRight")
    assert page.js(f"{PLAYER}.frame") == 11
    p.keyboard.press("ArrowLeft")
    assert page.js(f"{PLAYER}.frame") == 10
    p.keyboard.press("Space")
    p.wait_for_timeout(300)
    assert page.js(f"{PLAYER}.playing")
    p.keyboard.press("Space")
    assert not page.js(f"{PLAYER}.playing") and page.js(f"{PLAYER}.frame") > 10
    p.keyboard.press("End")
    assert page.js(f"{PLAYER}.frame") == page.js(f"{PLAYER}.frames") - 1
    p.select_option("select.speed", "10")                 # faster: more run time per second
    p.keyboard.press("Home")
    p.click("button.play")
    p.wait_for_timeout(500)
    assert page.js(f"{PLAYER}.time()") > 2.0
    assert page.errors == []


def test_scrubbing_puts_the_agents_where_the_trajectory_says(page, report):
    _, run, _ = report
    traj = Trajectory.load(run / "trajectory.npz")
    shots = []
    for when in (0.0, 7.5, 20.0):
        k = int(np.argmin(np.abs(traj.t - when)))
        page.page.locator("input.scrub").first.fill(str(k))      # the slider, as a user drags it
        assert page.js(f"{PLAYER}.frame") == k
        assert page.js(f"{PLAYER}.time()") == pytest.approx(when, abs=1e-4)
        assert page.page.locator(".clock").first.inner_text() == f"t = {when:.2f} s"
        shown = np.array(page.js(f"{PLAYER}.agentPositions()"))
        np.testing.assert_allclose(shown, traj.positions[k, 0], atol=1e-5)
        img = page.canvas_image()
        agents, obstacle = page.pixels(traj.positions[k, 0]), page.pixels(traj.obstacles[k, 0])
        for i, xy in enumerate(agents):                           # the pixels where trajectory.npz puts each agent
            assert near(img, xy, GREEN if i == int(traj.leader) else BLUE), (when, i, xy)
        assert near(img, obstacle[0], ORANGE), (when, obstacle)
        shots.append(img)
    for img in shots:                                            # not blank
        assert len(np.unique(img.reshape(-1, 3), axis=0)) > 30
        assert (np.abs(img.astype(int) - 255).sum(axis=2) > 30).mean() > 0.01
    assert not np.array_equal(shots[0], shots[1]) and not np.array_equal(shots[1], shots[2])
    assert not np.array_equal(shots[0], shots[2])


def test_hovering_an_agent_shows_its_number_state_and_nearest_obstacle(page, report):
    _, run, _ = report
    traj = Trajectory.load(run / "trajectory.npz")
    k = len(traj.t) - 1
    page.page.keyboard.press("End")
    box = page.page.locator("canvas.view").first.bounding_box()
    x, y = traj.positions[k, 0, 3]
    (cx, cy), = page.pixels([(x, y)])
    page.page.mouse.move(box["x"] + cx, box["y"] + cy)
    tip = page.page.locator(".tip").first
    tip.wait_for(state="visible")
    text = tip.inner_text()
    d = float(np.hypot(*(traj.obstacles[k, 0, 0] - traj.positions[k, 0, 3])))
    assert text.startswith("agent 4 · follower"), text
    assert f"position ({x:.2f}, {y:.2f}) m" in text
    error = float(re.search(r"formation error (\S+) m", text)[1])
    assert error == pytest.approx(traj.error[k, 0, 3], rel=0.01)
    assert "avoidance off" in text and "links 3 up, 0 down" in text
    assert f"nearest obstacle 1 at {d:.3f} m" in text
    page.page.mouse.move(box["x"] + 2, box["y"] + 2)
    tip.wait_for(state="hidden")


def test_links_are_coloured_up_and_down(browser, tmp_path):
    folder = tmp_path / "hand"
    folder.mkdir()
    traj = hand_trajectory()
    traj.save(folder / "trajectory.npz")                  # a bare run: no metrics, no scenario, no figures
    assert main(["report", str(folder)]) == 0
    page = Page(browser, folder / "report.html")
    try:
        assert page.errors == []
        for when, up in ((0.5, True), (3.0, False)):      # link 1-2 goes down at 1 s
            page.js(f"(t) => {PLAYER}.seekTime(t)", when)
            k = int(np.argmin(np.abs(traj.t - when)))
            img = page.canvas_image()
            p0, p1 = traj.positions[k, 0, 0], traj.positions[k, 0, 1]
            along = page.pixels([(p0[0], v) for v in np.linspace(p0[1] + 0.5, p1[1] - 0.5, 15)])
            blue = sum(near(img, xy, BLUE, radius=1, tol=90) for xy in along)    # antialiased: blended with white
            red = sum(near(img, xy, RED, radius=1, tol=90) for xy in along)
            assert (blue, red) == (15, 0) if up else (blue == 0 and red >= 5), (when, blue, red)
            assert f"links down {0 if up else 1} of 2" in page.page.locator(".live").inner_text()
    finally:
        page.close()


def test_the_timeline_seeks_on_a_click(page):
    g = page.js(f"{PLAYER}.tgeom")
    timeline = page.page.locator("canvas.timeline").first
    timeline.scroll_into_view_if_needed()
    box = timeline.bounding_box()
    page.page.mouse.click(box["x"] + g["left"] + g["width"] * 0.5, box["y"] + 20)
    assert page.js(f"{PLAYER}.time()") == pytest.approx(0.5 * (g["t0"] + g["t1"]), abs=0.1)


def sort_column(p, heads, name):
    """Click the header ``name``; the ``data-sort`` keys of its column, top to bottom, and its aria-sort."""
    c = heads.all_inner_texts().index(name)
    heads.nth(c).click()
    keys = p.eval_on_selector_all("table.sortable tbody tr", f"rows => rows.map(r => r.cells[{c}].dataset.sort)")
    return keys, heads.nth(c).get_attribute("aria-sort")


def test_the_comparison_table_sorts(page):
    p = page.page
    p.click("button.tab[data-section='1']")
    assert p.locator("section[data-section='1']").is_visible()
    assert not p.locator("section[data-section='0']").is_visible()
    heads = p.locator("section[data-section='1'] table.sortable th")
    assert p.eval_on_selector_all("table.sortable tbody tr", "rows => rows.map(r => r.cells[1].textContent)") == \
        ["paper", "apf"]                                          # compare's order
    assert sort_column(p, heads, "law") == (["apf", "paper"], "ascending")
    assert sort_column(p, heads, "law") == (["paper", "apf"], "descending")
    keys, order = sort_column(p, heads, "min clearance")
    assert [float(k) for k in keys] == sorted(float(k) for k in keys) and order == "ascending"
    assert page.errors == []


def test_numbers_sort_as_numbers_and_blanks_stay_last(browser, report, tmp_path):
    import csv

    _, _, cmp = report
    rows = list(csv.DictReader((cmp / "comparison.csv").open()))
    header = list(rows[0])
    made = []
    for law, clearance, recovery in (("b", "10.5", "3.0"), ("a", "2.25", ""), ("c", "0.75", "12.0")):
        made.append({**rows[0], "law": law, "min_clearance_mean": clearance, "recovery_time_mean": recovery})
    folder = tmp_path / "cmp"
    folder.mkdir()
    with (folder / "comparison.csv").open("w", newline="") as fh:
        w = csv.DictWriter(fh, header)
        w.writeheader()
        w.writerows(made)
    assert main(["report", str(folder)]) == 0
    page = Page(browser, folder / "report.html")
    try:
        heads = page.page.locator("table.sortable th")
        assert sort_column(page.page, heads, "min clearance") == (["0.75", "2.25", "10.5"], "ascending")  # not as text
        assert sort_column(page.page, heads, "min clearance")[0] == ["10.5", "2.25", "0.75"]
        assert sort_column(page.page, heads, "recovery time") == (["3.0", "12.0", ""], "ascending")
        assert sort_column(page.page, heads, "recovery time") == (["12.0", "3.0", ""], "descending")  # blank last
        assert page.page.locator("table.sortable tbody tr:last-child td").nth(1).inner_text() == "a"
        assert page.errors == []
    finally:
        page.close()


def test_a_1100_agent_run_stays_under_20_mb_and_opens_in_under_2_s(browser, tmp_path):
    from reformation.core.files import atomic_write_bytes
    from reformation.outputs.save import scenario_toml
    from reformation.studies.swarm import lattice_swarm

    toml = tmp_path / "swarm.toml"
    scenario = lattice_swarm(1100, 15, duration=30.0)
    atomic_write_bytes(toml, scenario_toml(scenario).encode())          # as `reformation swarm` writes it
    run = tmp_path / "swarm"
    assert main(["run", str(toml), "--no-figures", "--out", str(run)]) == 0
    assert main(["report", str(run)]) == 0
    size = (run / "report.html").stat().st_size
    assert size < PAGE_LIMIT, size
    page = Page(browser, run / "report.html", width=1280, height=900)
    try:
        opened_ms = page.js("window.reformationReport.openMs")     # navigation start to the first frame drawn
        assert opened_ms < 1000 * OPEN_LIMIT_S and page.open_s < OPEN_LIMIT_S, (opened_ms, page.open_s)
        assert page.errors == [] and page.requests == [page.url]
        assert page.js(f"{PLAYER}.n") == 1100 and page.js(f"{PLAYER}.frames") == 601   # every instant kept
        page.page.click("button.play")
        page.page.wait_for_timeout(500)
        assert page.js(f"{PLAYER}.frame") > 0
    finally:
        page.close()
