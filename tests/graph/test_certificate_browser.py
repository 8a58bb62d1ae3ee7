"""The calibration certificate of a real run, in a real browser: `labtwin calibrate --spec`
of the shared tiny run's bag (with a UUT serial in its scenario) writes certificate.html and
.pdf; Debian's chromium, driven by Playwright, loads the page with no console error, every
figure decoded, the values of results.yaml in its cells and a PDF printed from it."""

from __future__ import annotations

import math
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
import yaml

from harness import DATA
from labtwin_cli.certificate import DISPLAY
from labtwin_cli.cli import main

CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
                 "--no-first-run", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync"]
SERIAL, MODEL = "SN-0042", "TWIN-T1"
# gyro misalignment 1e-4..3e-4 rad (20-60 arcsec) in tiny.yaml: 0.1 arcsec fails
SPEC = "gyro.bias: 20 deg/h\ngyro.misalignment: 0.1 arcsec\naccel.bias: 10 mg\n"
LIMITS = {"gyro.bias": 20 * math.pi / 648000, "gyro.misalignment": 0.1 * math.pi / 648000,
          "accel.bias": 10e-3 * 9.80665}


def chromium() -> Path:
    """/usr/bin/chromium, installed from Debian's packages where it is missing."""
    if not CHROMIUM.exists() and shutil.which("apt-get"):
        subprocess.run(["apt-get", "install", "-y", "-qq", "chromium"], capture_output=True,
                       timeout=600, check=False)
    if not CHROMIUM.exists():
        pytest.skip(f"{CHROMIUM} does not exist and `apt-get install chromium` did not bring it")
    return CHROMIUM


@pytest.fixture(scope="module")
def certified(tiny_run, tmp_path_factory) -> Path:
    """`labtwin calibrate BAG --scenario (tiny.yaml + uut.*) --spec SPEC --out OUT`: OUT."""
    base = tmp_path_factory.mktemp("certificate")
    scenario = yaml.safe_load((DATA / "tiny.yaml").read_text())
    scenario["calibration_node"]["ros__parameters"].update({"uut.serial": SERIAL,
                                                            "uut.model": MODEL})
    (base / "scenario.yaml").write_text(yaml.safe_dump(scenario))
    (base / "spec.yaml").write_text(SPEC)
    out = base / "out"
    assert main(["calibrate", str(tiny_run / "bag"), "--scenario", str(base / "scenario.yaml"),
                 "--spec", str(base / "spec.yaml"), "--out", str(out)]) == 0
    return out


@pytest.mark.graph
def test_the_certificate_loads_in_chromium_with_the_results_values(certified):
    from playwright.sync_api import sync_playwright

    doc = yaml.safe_load((certified / "results.yaml").read_text())
    assert doc["uut"] == {"model": MODEL, "serial": SERIAL}
    assert (certified / "certificate.pdf").read_bytes()[:5] == b"%PDF-"
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=str(chromium()), args=CHROMIUM_ARGS)
        try:
            page = browser.new_page()
            errors: list[str] = []
            page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
            page.on("pageerror", lambda e: errors.append(str(e)))
            page.goto((certified / "certificate.html").resolve().as_uri(), wait_until="load")
            widths = page.eval_on_selector_all("img", "els => els.map(e => e.naturalWidth)")
            text = {id_: page.inner_text(f"#{id_}") for id_ in
                    ("uut-serial", "uut-model", "lab-table", "run-date", "overall")}
            rows = page.eval_on_selector_all("tr.estimate", """els => els.map(e => ({
                term: e.dataset.term, component: e.dataset.component, si: +e.dataset.value,
                u_si: +e.dataset.u, verdict: e.dataset.verdict,
                value: +e.querySelector('.value').textContent,
                u: +e.querySelector('.u').textContent}))""")
            terms = page.eval_on_selector_all("tr.term", "els => Object.fromEntries("
                                              "els.map(e => [e.dataset.term, e.dataset.verdict]))")
            pdf = page.pdf()
        finally:
            browser.close()
    assert errors == []
    assert len(widths) >= 2 and all(w > 0 for w in widths), widths
    assert text["uut-serial"] == SERIAL and text["uut-model"] == MODEL
    assert text["lab-table"] == doc["lab"]["table"] and text["run-date"] == doc["run"]["date"]
    assert pdf[:5] == b"%PDF-"
    checked = set()
    for row in rows:
        sensor, block = row["term"].split(".")
        index = ["xyz".index(axis) for axis in row["component"]]  # x -> [0], yz -> [1, 2]
        value, sigma = (float(np.asarray(m)[tuple(index)])
                        for m in (doc[sensor][block], doc["sigma"][sensor][block]))
        assert row["si"] == value and row["u_si"] == 2 * sigma  # the exact numbers
        factor = DISPLAY[row["term"]][0]  # deg/h, ug, ppm, arcsec
        assert row["u"] == pytest.approx(2 * sigma * factor, rel=0.03, abs=1e-12)  # 2 digits
        assert abs(row["value"] - value * factor) <= 0.05 * row["u"] + 1e-12
        limit = LIMITS.get(row["term"])
        expected = "no limit" if limit is None else "pass" if abs(value) + 2 * sigma <= limit \
            else "fail" if abs(value) - 2 * sigma > limit else "conditional"
        assert row["verdict"] == expected, row
        checked.add(row["term"])
    assert {"gyro.bias", "accel.misalignment"} <= checked
    assert terms["gyro.misalignment"] == "fail" and text["overall"] == "fail"
    assert terms["gyro.bias"] == terms["accel.bias"] == "pass"
    assert np.isfinite([r["value"] for r in rows]).all()


@pytest.mark.graph
def test_labtwin_report_rewrites_the_report_and_writes_the_certificate(tiny_run, tmp_path,
                                                                       capsys):
    run = tmp_path / "run"
    shutil.copytree(tiny_run, run, ignore=shutil.ignore_patterns("logs", "*.png", "report.md"))
    assert main(["report", str(run), "--certificate"]) == 0
    assert "## Estimates" in (run / "report.md").read_text()
    html = (run / "certificate.html").read_text()
    assert 'id="spec-source">none (grade ideal: give --spec)' in html  # tiny.yaml: no grade
    assert "http://" not in html and "https://" not in html  # nothing fetched
    assert main(["report", str(run), "--spec", str(tmp_path / "none.yaml")]) == 2
    assert "spec" in capsys.readouterr().err
