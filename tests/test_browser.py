"""The dashboard in a real browser (Debian chromium through Playwright) against a real uvicorn server:
log in with a key, open a subject, see its region plotted, query states, watch a job; nothing leaves localhost."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import time
from pathlib import Path
from urllib.parse import urlparse

import httpx
import pytest
from service_fixtures import ROOT, insert_shipped_region, insert_square_region

from app.core.config import Settings
from app.db import Database

CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
]
LOCAL_HOSTS = {"127.0.0.1", "localhost"}

pytestmark = pytest.mark.skipif(not CHROMIUM.exists(), reason="needs Debian's chromium at /usr/bin/chromium")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    data_dir = tmp_path_factory.mktemp("browser") / "data"
    port = free_port()
    balance = [sys.executable, "-m", "app.cli"]
    env = {**os.environ, "BALANCE_TRAINED_DIR": str(ROOT / "trained")}
    created = subprocess.run(
        [
            *balance,
            "users",
            "create",
            "--clinic",
            "Browser Clinic",
            "--email",
            "b@example.org",
            "--json",
            "--data-dir",
            str(data_dir),
        ],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        check=True,
    )
    key = json.loads(created.stdout)["api_key"]
    log = (data_dir / "server.log").open("w")
    process = subprocess.Popen(
        [*balance, "serve", "--workers", "0", "--port", str(port), "--data-dir", str(data_dir)],
        cwd=ROOT,
        env=env,
        stdout=log,
        stderr=subprocess.STDOUT,
    )
    base = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + 900  # a loaded machine takes minutes to import torch and MuJoCo
    while time.monotonic() < deadline:
        try:
            if httpx.get(f"{base}/api/v1/health", timeout=1).status_code in (200, 503):  # 503: no workers (0 here)
                break
        except httpx.HTTPError:
            time.sleep(0.3)
    else:
        process.terminate()
        raise AssertionError((data_dir / "server.log").read_text())
    yield base, key, data_dir
    process.terminate()
    process.wait(timeout=20)


def open_subject(p, base: str, key: str, subject_id: int, route=None, **context_options):
    """Chromium logged in with the key, on the subject's page with its plot drawn: (browser, page)."""
    browser = p.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_ARGS, headless=True)
    context = browser.new_context(**context_options)
    if route is not None:
        context.route("**/*", route)
    page = context.new_page()
    page.goto(base + "/")
    page.fill("#api_key", key)
    page.click("#login")
    page.wait_for_selector(f"a[href='/subjects/{subject_id}']")
    page.click(f"a[href='/subjects/{subject_id}']")
    page.wait_for_selector("#region-plot .main-svg", timeout=30_000)
    return browser, page


def test_subject_page_plots_regions_and_queries_states_locally(server):
    from playwright.sync_api import sync_playwright

    base, key, data_dir = server
    api = httpx.Client(base_url=base, headers={"X-API-Key": key})
    subject = api.post("/api/v1/subjects", json={"label": "Browser subject"}).json()
    db = Database(Settings(data_dir=data_dir).resolved_database_url())
    clinic_id = db.engine.connect().exec_driver_sql(f"SELECT clinic_id FROM subjects WHERE id={subject['id']}").scalar()
    region_id = insert_square_region(db, clinic_id, subject["id"])
    db.dispose()
    queued = api.post("/api/v1/jobs", json={"kind": "region", "subject_id": subject["id"], "trials": 16}).json()

    outside: list[str] = []

    def only_localhost(route):
        if urlparse(route.request.url).hostname in LOCAL_HOSTS:
            route.continue_()
        else:
            outside.append(route.request.url)
            route.abort()

    with sync_playwright() as p:
        browser, page = open_subject(p, base, key, subject["id"], only_localhost)
        names = page.evaluate("() => document.getElementById('region-plot').data.map(t => t.name)")
        assert any(n.startswith(f"#{region_id}") and n.endswith("PBR") for n in names), names
        assert any("LIP limit" in n for n in names) and "zero velocity" in names
        assert page.locator("#region-plot .scatterlayer .trace").count() >= len(names)
        # Live job status from the API, polled with the login cookie.
        status = page.locator(f"[data-job='{queued['id']}'] .status")
        page.wait_for_function("el => el.textContent.startsWith('queued')", arg=status.element_handle())

        page.fill("#states", "0.0, 0.0\n0.2, 0.0")
        page.click("#query")
        page.wait_for_selector("#margins")
        rows = page.locator("#margins ~ table tbody tr")
        assert rows.count() == 2
        assert rows.nth(0).locator("td").nth(2).inner_text() == "yes"
        assert rows.nth(1).locator("td").nth(2).inner_text() == "no"
        names = page.evaluate("() => document.getElementById('region-plot').data.map(t => t.name)")
        assert "queried: recoverable" in names

        page.goto(f"{base}/compare?a={region_id}&b={region_id}")
        page.wait_for_selector(".main-svg")
        assert "IoU" in page.content()
        browser.close()
    assert outside == [], f"requests left localhost: {outside}"


def no_horizontal_overflow(page, selectors: tuple[str, ...]) -> dict:
    """Each selector's elements, and the page, as wide as their box or narrower: {selector: overflowing px}."""
    return page.evaluate(
        """selectors => {
          const out = {page: document.documentElement.scrollWidth - window.innerWidth};
          for (const s of selectors) for (const [i, el] of [...document.querySelectorAll(s)].entries()) {
            const box = el.getBoundingClientRect();
            out[s + '#' + i] = Math.max(el.scrollWidth - el.clientWidth, box.right - window.innerWidth);
          }
          return out;
        }""",
        list(selectors),
    )


def test_subject_summary_margin_form_and_overlaid_compare_at_1024_and_1400_px(server):
    from playwright.sync_api import sync_playwright

    base, key, data_dir = server
    api = httpx.Client(base_url=base, headers={"X-API-Key": key})
    subject = api.post("/api/v1/subjects", json={"label": "Weak 30", "profile": {"strength": 0.7}}).json()
    db = Database(Settings(data_dir=data_dir).resolved_database_url())
    clinic_id = db.engine.connect().exec_driver_sql(f"SELECT clinic_id FROM subjects WHERE id={subject['id']}").scalar()
    profiles = ROOT / "trained" / "method1" / "profiles"
    reference_id = insert_shipped_region(db, profiles / "healthy", None, None, reference=True)
    older = insert_shipped_region(db, profiles / "left_weak30", clinic_id, subject["id"])
    region_id = insert_shipped_region(db, profiles / "weak30", clinic_id, subject["id"])
    db.dispose()

    with sync_playwright() as p:
        browser, page = open_subject(p, base, key, subject["id"], viewport={"width": 1024, "height": 800})
        summary = page.locator(f".clinical-summary[data-region='{region_id}']")
        text = summary.inner_text()
        assert f"healthy reference #{reference_id}, sampled the same way (1000 trials)" in text
        assert "89% of the healthy reference, and its backward reach 61% of the healthy one: reduced" in text
        assert "2.7 cm behind it (healthy 4.4 cm)" in text
        assert "not a diagnosis" in text and "75 kg" in text and "at least 80%" in text
        assert page.locator("#glossary dt", has_text="XcoM").count() == 1
        assert page.locator("#query-region").input_value() == str(region_id)  # the newest region
        assert max(no_horizontal_overflow(page, ("#plot", "#region-plot")).values()) <= 0

        # A typo keeps what was typed and the chosen region; spaces and tabs separate like commas.
        page.select_option("#query-region", str(older))
        page.fill("#states", "0.0 0.0\n0.01\t0.1\nnot a state")
        page.click("#query")
        page.wait_for_selector(".error")
        assert "line 3" in page.locator(".error").inner_text()
        assert page.locator("#states").input_value() == "0.0 0.0\n0.01\t0.1\nnot a state"
        assert page.locator("#query-region").input_value() == str(older)
        page.fill("#states", "0.0 0.0\n0.01\t0.1")
        page.click("#query")
        page.wait_for_selector("#margins")
        assert page.locator("#margins ~ table tbody tr").count() == 2
        assert page.locator("#states").input_value() == "0.0 0.0\n0.01\t0.1"

        page.select_option("#compare-a", str(region_id))
        page.select_option("#compare-b", str(older))
        page.click("#compare")
        page.wait_for_selector("#compare-plot .main-svg")
        assert page.url.endswith(f"/compare?a={region_id}&b={older}")
        for width in (1024, 1400):
            page.set_viewport_size({"width": width, "height": 800})
            page.goto(f"{base}/compare?a={region_id}&b={reference_id}")
            page.wait_for_selector("#compare-plot .main-svg")
            traces = page.evaluate(
                "() => document.getElementById('compare-plot').data.map(t => [t.name, t.line && t.line.color])"
            )
            colours = {name.split(" ")[0]: colour for name, colour in traces if name.endswith("PBR")}
            assert set(colours) == {f"#{region_id}", f"#{reference_id}"}, traces
            assert len(set(colours.values())) == 2  # one plot, distinct colours
            overflow = no_horizontal_overflow(page, ("#plot", "#compare-plot", ".row > div", "table"))
            assert max(overflow.values()) <= 0, (width, overflow)
        browser.close()
