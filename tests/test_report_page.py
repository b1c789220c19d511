"""The convergence report as a reader sees it: opened in headless Chromium (Debian's), its
configuration and analysis tables, its figures and their vector files.

``REPORT_SCREENSHOTS=docs`` keeps the screenshot (docs/report_convergence.png)."""

import os
import re
import shutil
from pathlib import Path

import pytest

from studies.ilc_report import run_report

DATA = Path(__file__).parent / "data" / "openmodelica"
CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
SHOTS = Path(os.environ.get("REPORT_SCREENSHOTS", ""))
TOML = """
[plant]
fmu = "Mass_Damper.fmu"
inputs = ["f"]
outputs = ["y"]

[reference]
sine = { amplitude = 0.01, frequency_hz = 1.0, offset = -0.5 }

[learning]
law = "p-type"
q_filter_hz = "auto"

[trial]
duration = 1.0
step = 1e-3
iterations = 10
"""


@pytest.mark.skipif(not Path(CHROMIUM).exists(), reason="needs Debian's chromium (.ci/run installs it)")
def test_the_report_reads_as_a_paper_would_need_it(tmp_path):
    shutil.copy(DATA / "Mass_Damper.fmu", tmp_path)
    (tmp_path / "report.toml").write_text(TOML)
    run_report(tmp_path / "report.toml", tmp_path / "out")
    figures = tmp_path / "out" / "figures"
    for name in ("error_norm", "frequency", "trajectories"):
        assert (figures / f"{name}.pdf").read_bytes()[:5] == b"%PDF-"
        assert "<svg" in (figures / f"{name}.svg").read_text()[:2000]
    sync_playwright = pytest.importorskip("playwright.sync_api").sync_playwright
    with sync_playwright() as playwright:
        browser = playwright.chromium.launch(executable_path=CHROMIUM, args=["--headless", "--no-sandbox"])
        page = browser.new_page(viewport={"width": 1200, "height": 900})
        page.goto((tmp_path / "out" / "report.html").as_uri())
        headings = page.locator("h2").all_inner_texts()
        assert headings[:3] == ["Configuration", "Analysis on the linear model", "Error norm per trial"]
        loaded = page.evaluate("() => [...document.images].map(i => i.complete && i.naturalWidth > 0)")
        text = page.inner_text("body")
        shot = (SHOTS if SHOTS.name else tmp_path) / "report_convergence.png"
        page.screenshot(path=str(shot), full_page=True)
        browser.close()
    assert loaded == [True, True, True]
    assert "Q-filter\t15.97 Hz" in text and "lead\t2 sample(s) = 2 ms" in text
    assert "default: from the frequency-domain condition" in text
    assert not re.search(r"\d\.\d{7,}", text), "raw Python floats on the page"
    assert "True" not in text and "False" not in text
    assert shot.stat().st_size > 50_000
