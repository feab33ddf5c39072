"""qsim.reports.html, qsim.reports.sankey and ``qsim report``: Sankey balance, self-containment, errors, and a real browser."""

from __future__ import annotations

import copy
import dataclasses
import os
import re
import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np
import pytest

import qsim
from cli_helpers import error_line, invoke
from qsim.io.output import write_timeseries
from qsim.io.resources import bundled_names
from qsim.reports.html import Report, write_report
from qsim.reports.plots import available_kinds
from qsim.reports.sankey import Sankey, sankey_flows
from qsim.studies.compare import read_result

VEHICLES = bundled_names("vehicles")
CYCLES = ("udds", "us06", "hwfet")


@pytest.fixture(scope="module")
def saved(tmp_path_factory) -> dict[str, Path]:
    folder = tmp_path_factory.mktemp("results")
    return {v: write_timeseries(qsim.simulate(v, "us06"), folder / f"{v}.parquet") for v in VEHICLES}


@pytest.fixture(scope="module")
def reports(saved, tmp_path_factory) -> dict[str, tuple[Path, Report]]:
    """The report of every vehicle's saved US06 result, written to an HTML file."""
    folder = tmp_path_factory.mktemp("reports")
    return {v: (folder / f"{v}.html", write_report(read_result(saved[v]), folder / f"{v}.html")) for v in VEHICLES}


# ---------------------------------------------------------------- Sankey balance


def balance_error_j(sk: Sankey, summary: dict) -> float:
    """|Σ outflows − (source energy + released energy − residual)|, computed from the summary.

    Source energy = Σ of the positive source lines; released = Σ |negative loss lines|. Outflows are
    the links into terminal nodes (loss lines and net charge stored).
    """
    positive_sources = sum(v for v in summary["sources_j"].values() if v > 0)
    released = sum(-v for v in summary["losses_j"].values() if v < 0)
    expected = positive_sources + released - summary["balance_residual_j"]
    terminals = {n.key for n in sk.nodes if n.kind in ("line", "stored")}
    outflows = sum(lk.value_j for lk in sk.links if lk.target in terminals)
    return abs(outflows - expected)


def check_sankey(sk: Sankey, summary: dict) -> None:
    scale = sum(abs(v) for v in summary["sources_j"].values()) + sum(abs(v) for v in summary["losses_j"].values())
    tol = 1e-8 * scale  # lines below 1e-9 of the scale are left out as round-off
    assert balance_error_j(sk, summary) <= tol
    # every loss line with a positive total reaches its own terminal with exactly its energy
    for k, v in summary["losses_j"].items():
        into = [lk.value_j for lk in sk.links if lk.target == f"line:{k}"]
        if v > tol:
            assert into == [pytest.approx(v, rel=1e-12)], k
        elif v < -tol:
            assert sum(lk.value_j for lk in sk.links if lk.source == f"rel:{k}") == pytest.approx(-v, rel=1e-12)
    # nodes in the middle conserve what they pass on (the hub passes on its inflow minus the residual)
    for n in sk.nodes:
        if n.kind == "group":
            assert sk.inflow_j(n.key) == pytest.approx(sk.outflow_j(n.key), rel=1e-12, abs=tol)
    assert all(lk.value_j > 0 for lk in sk.links)


@pytest.mark.parametrize("vehicle", VEHICLES)
@pytest.mark.parametrize("cycle", CYCLES)
def test_sankey_flows_sum_to_source_minus_residual(vehicle, cycle):
    s = qsim.simulate(vehicle, cycle).summary()
    sk = sankey_flows(s)
    check_sankey(sk, s)
    # with nothing released, the loss lines alone sum to the source energy minus the residual
    if all(v >= 0 or abs(v) < 1e-6 for v in s["losses_j"].values()) and all(v >= 0 for v in s["sources_j"].values()):
        lines = sum(lk.value_j for lk in sk.links if lk.target.startswith("line:"))
        assert lines == pytest.approx(sum(s["sources_j"].values()) - s["balance_residual_j"], rel=1e-9)


def test_negative_lines_become_released_and_stored():
    s = copy.deepcopy(qsim.simulate("compact_bev", "udds").summary())
    s["losses_j"]["kinetic"] = -2.0e5  # the cycle ends slower than it began
    s["losses_j"]["grade"] = -1.0e5  # net descent
    s["sources_j"]["battery_stored"] = -3.0e5  # the battery ends fuller (net charge)
    s["sources_j"]["unserved"] = 0.0
    s["balance_residual_j"] = sum(s["sources_j"].values()) - sum(s["losses_j"].values())
    sk = sankey_flows(s)
    kinds = {n.key: n.kind for n in sk.nodes}
    assert kinds["rel:kinetic"] == kinds["rel:grade"] == "released"
    assert kinds["stored:battery_stored"] == "stored" and kinds["hub"] == "hub"
    assert "src:battery_stored" not in kinds
    check_sankey(sk, s)


def test_the_balance_check_can_fail():
    s = qsim.simulate("midsize_conventional", "us06").summary()
    sk = sankey_flows(s)
    check_sankey(sk, s)
    dropped = dataclasses.replace(sk, links=tuple(lk for lk in sk.links if lk.target != "line:aero"))
    with pytest.raises(AssertionError):
        check_sankey(dropped, s)
    wrong = copy.deepcopy(s)
    wrong["balance_residual_j"] = 0.01 * sum(s["sources_j"].values())
    assert balance_error_j(sk, wrong) > 1e3


# ---------------------------------------------------------------- the HTML file


EXTERNAL = [
    re.compile(r"https?:", re.IGNORECASE),
    re.compile(r"//"),  # protocol-relative URLs (data URIs are removed first: base64 may hold '//')
    re.compile(r"""(?:src|href|xlink:href|action|poster)\s*=\s*(?!["']?(?:data:|#))""", re.IGNORECASE),
    re.compile(r"url\(\s*(?!['\"]?(?:data:|#))", re.IGNORECASE),
    re.compile(r"@import", re.IGNORECASE),
    re.compile(r"<link\b", re.IGNORECASE),
    re.compile(r"\b(?:fetch|XMLHttpRequest|WebSocket|EventSource|sendBeacon)\b"),
]


def external_references(page: str) -> list[str]:
    """Every piece of ``page`` that could make the browser load something."""
    stripped = re.sub(r"data:[a-z/+.-]+;base64,[A-Za-z0-9+/=]+", "data:", page)
    return [m.group(0) for rx in EXTERNAL for m in rx.finditer(stripped)]


def test_the_url_check_finds_what_it_should():
    assert external_references('<img src="https://x.org/a.png">')
    assert external_references('<img src="a.png">')
    assert external_references('<script src="//cdn.example/x.js"></script>')
    assert external_references("<style>body{background:url(x.png)}</style>")
    assert not external_references('<img src="data:image/png;base64,iVBOR//w==">')
    assert not external_references('<a href="#plots">plots</a>')


@pytest.mark.parametrize("vehicle", VEHICLES)
def test_report_is_self_contained(vehicle, saved, reports):
    path, rep = reports[vehicle]
    page = path.read_text(encoding="utf-8")
    assert page == rep.html
    assert external_references(page) == []
    assert "<svg" in page and "data:image/png;base64," in page
    data = read_result(saved[vehicle])
    assert page.count("<figure") == page.count("data:image/png;base64,") == len(available_kinds(data))
    s = data.summary
    for text in (s["vehicle_sha256"], s["cycle_sha256"], f"qsim version (run)</th><td>{s['qsim_version']}"):
        assert text in page
    assert "Parameters (vehicle file)" in page and rep.notes == ()


def test_write_report_from_a_run_and_the_cli(tmp_path, saved):
    out = tmp_path / "r.html"
    write_report(qsim.simulate("compact_bev", "udds"), out)
    assert out.read_text(encoding="utf-8").startswith("<!DOCTYPE html>")
    assert [p.name for p in tmp_path.iterdir()] == ["r.html"]  # atomic: no temporary file left
    r = invoke("report", "compact_bev", "udds", "-o", str(tmp_path / "cli.html"))
    assert r.exit_code == 0, r.output
    r = invoke("report", "--from", str(saved["midsize_conventional"]), "-o", str(tmp_path / "from.html"))
    assert r.exit_code == 0, r.output
    assert "midsize_conventional on us06" in (tmp_path / "from.html").read_text(encoding="utf-8")


def test_report_of_a_result_whose_vehicle_file_is_gone(tmp_path):
    src = Path(qsim.load_vehicle("compact_bev").source)
    mine = tmp_path / "gone.toml"
    mine.write_text(src.read_text(encoding="utf-8").replace('name = "compact_bev"', 'name = "gone"'),
                    encoding="utf-8")
    saved = write_timeseries(qsim.simulate(mine, "udds"), tmp_path / "gone.parquet")
    mine.unlink()
    r = invoke("report", "--from", str(saved), "-o", str(tmp_path / "gone.html"))
    assert r.exit_code == 0, r.output
    assert "Warning: " in r.output and "cannot find the vehicle file" in r.output
    page = (tmp_path / "gone.html").read_text(encoding="utf-8")
    assert "cannot find the vehicle file" in page and external_references(page) == []


def test_cli_report_errors(tmp_path, saved):
    (tmp_path / "plain").write_text("a file, not a folder")
    assert "cannot create the output folder" in error_line(
        invoke("report", "compact_bev", "udds", "-o", str(tmp_path / "plain" / "r.html")))
    assert "unknown report format" in error_line(invoke("report", "compact_bev", "udds", "-o", str(tmp_path / "r.pdf")))
    assert "missing VEHICLE and CYCLE" in error_line(invoke("report", "-o", str(tmp_path / "r.html")))
    assert "not both" in error_line(invoke("report", "compact_bev", "udds", "--from", str(saved["compact_bev"]),
                                           "-o", str(tmp_path / "r.html")))
    bad = tmp_path / "bad.parquet"
    import pyarrow as pa
    import pyarrow.parquet as pq

    pq.write_table(pa.table({"speed": np.arange(3.0)}), bad)
    assert "not a qsim result" in error_line(invoke("report", "--from", str(bad), "-o", str(tmp_path / "r.html")))
    assert "bundled cycle" in error_line(invoke("report", "compact_bev", "nosuchcycle", "-o", str(tmp_path / "r.html")))
    assert "strateg" in error_line(invoke("report", "compact_bev", "udds", "--strategy", "thermostat",
                                          "-o", str(tmp_path / "r.html")))
    assert not list(tmp_path.glob("*.html"))


# ---------------------------------------------------------------- a real browser


def _chromium() -> str | None:
    for name in ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable"):
        path = shutil.which(name)
        if path:
            return path
    return None


CHROMIUM_FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                  "--disable-background-networking", "--disable-component-update", "--disable-sync",
                  "--disable-default-apps", "--disable-extensions", "--enable-logging=stderr", "--v=0"]


def _run_chromium(binary: str, *args: str) -> subprocess.CompletedProcess:
    with tempfile.TemporaryDirectory() as profile:
        return subprocess.run([binary, *CHROMIUM_FLAGS, f"--user-data-dir={profile}", *args],
                              capture_output=True, text=True, timeout=120,
                              env={**os.environ, "HOME": profile}, check=False)


@pytest.mark.parametrize("vehicle", VEHICLES)
def test_report_renders_in_headless_chromium(vehicle, reports, tmp_path):
    binary = _chromium()
    if binary is None:
        pytest.skip("chromium is not installed (Debian: apt-get install -y chromium)")
    url = reports[vehicle][0].resolve().as_uri()
    shot = tmp_path / "shot.png"
    dom = _run_chromium(binary, "--dump-dom", f"--screenshot={shot}", "--window-size=1280,2000",
                        "--hide-scrollbars", url)
    assert dom.returncode == 0, dom.stderr[-2000:]
    # the inline scripts ran (ready marker = number of diagrams and images) and no script error was caught
    m = re.search(r'<html[^>]*data-qsim-ready="(\d+)"', dom.stdout)
    assert m and int(m.group(1)) >= 4, dom.stdout[:500]
    html_tag = re.search(r"<html[^>]*>", dom.stdout).group(0)
    assert "data-qsim-error" not in html_tag, html_tag
    # the page logs nothing to the console: no script error, no blocked (external) load
    console = [ln for ln in dom.stderr.splitlines() if "CONSOLE" in ln or "Uncaught" in ln]
    assert console == []

    assert shot.is_file(), dom.stderr[-2000:]
    import matplotlib.image

    img = matplotlib.image.imread(str(shot))
    assert img.shape[0] >= 1000 and img.shape[1] >= 1000
    grey = img[..., :3].mean(axis=2)
    assert grey.std() > 0.05  # not a blank page
    assert (grey < 0.5).mean() > 0.01  # some ink: text, diagram, plots
    colourful = (img[..., :3].max(axis=2) - img[..., :3].min(axis=2)) > 0.1
    assert colourful.mean() > 0.02  # the Sankey bands and the plots are in colour
