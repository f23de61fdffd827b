"""``--report FILE.html``: one self-contained page per run, checked in a real browser (headless Chromium).

The fast tests read the page as text (no network, no script, everything escaped, every image a PNG);
the browser tests (slow: they run the commands and start Chromium) load each kind of report at 1280 x
800 and check what a person sees: no console error, no request but the page itself, the verdict and the
KPI table above the fold and within the width, every image decoded."""

from __future__ import annotations

import base64
import json
import os
import re
import struct
from pathlib import Path

import pytest

from twin.report.html import CSP, Figure, Report, Table, render_page

from helpers import one_line_error, run_twin

ROBOT_ALONE = Path(__file__).parent / "configs" / "robot_alone.toml"
KINDS = ("validate", "evaluate", "simulate", "whatif")


def _png(width: int = 4, height: int = 3) -> bytes:
    from twin.plotting import plt
    from twin.report.html import figure_png

    fig, ax = plt.subplots(figsize=(width, height))
    ax.plot([0, 1], [1, 0])
    return figure_png(fig)


def make_reports(folder: Path) -> dict[str, Path]:
    """Each kind of report, made by its command (the docs' screenshots are of these)."""
    folder = Path(folder)
    trace = folder / "day.csv"
    run_twin("simulate", "--days", "1", "--trace", trace, "--report", folder / "simulate.html", check=True)
    proc = run_twin("validate", "--log", trace, "--report", folder / "validate.html")
    assert proc.returncode in (0, 1), proc.stderr
    run_twin("evaluate", "--policy", "static,feedback", "--weeks", "1", "--report", folder / "evaluate.html",
             check=True)
    run_twin("whatif", "--set", "robot.speed_max=1.0,1.1,1.2", "--set", "feedback.buffer_target=2,4", "--days", "1",
             "--seeds", "2", "--report", folder / "whatif.html", check=True)
    return {kind: folder / f"{kind}.html" for kind in KINDS}


# -- the page as text -----------------------------------------------------------------------------

def test_the_page_is_self_contained_escaped_and_its_images_are_pngs():
    png = _png()
    r = Report("validate", "a <b>title</b>", "FAIL: <script>alert(1)</script>", "fail",
               [("robot & co: off by 7%", False), ("human: fine", True)],
               Table(["station", "OEE"], [["<img src=x onerror=alert(1)>", "87%"]], "KPIs"),
               figures=[Figure(png, "a figure")], config_toml='[line]\nshift_order = "<123>"\n',
               command="twin validate --log 'a b.csv'", version="0.1.0")
    page = render_page(r)
    assert page.startswith("<!DOCTYPE html>") and f'content="{CSP}"' in page
    assert "<script" not in page and "onerror=alert" not in page.replace("onerror=alert(1)&gt;", "")
    assert "&lt;script&gt;alert(1)&lt;/script&gt;" in page and "&lt;img src=x onerror=alert(1)&gt;" in page
    assert "robot &amp; co" in page and "&lt;123&gt;" in page and "twin validate --log &#x27;a b.csv&#x27;" in page
    assert not re.search(r"""(src|href)=["'](?!data:image/png;base64,)""", page)  # nothing but data URIs
    uris = re.findall(r'src="data:image/png;base64,([^"]+)"', page)
    assert len(uris) == 1 and base64.b64decode(uris[0]) == png
    assert page.index('id="verdict"') < page.index('id="kpis"') < page.index('id="figures"') < page.index('id="config"')
    with pytest.raises(ValueError):
        render_page(Report("x", "t", "h", figures=[Figure(b"GIF89a", "not a png")]))


def test_report_flags_are_checked_before_any_work(tmp_path):
    one_line_error(run_twin("simulate", "--report", tmp_path / "r.htm"), "--report", "must end in .html")
    one_line_error(run_twin("simulate", "--report", tmp_path / "missing" / "r.html"), "folder", "does not exist")
    one_line_error(run_twin("simulate", "--report-still"), "--report-still renders the still of --report")
    assert list(tmp_path.iterdir()) == []


def test_a_simulate_report_carries_its_kpis_config_and_command(tmp_path):
    out = tmp_path / "day.html"
    proc = run_twin("simulate", "--days", "1", "--config", ROBOT_ALONE, "--json", "--report", out)
    assert proc.returncode == 0, proc.stderr
    totals = json.loads(proc.stdout)["totals"]
    page = out.read_text()
    assert f"{totals['good_products']} good products in 1 working day under static" in page
    oee = totals["oee"]
    assert f"<td>the run</td><td>{100 * oee['oee']:.1f}%</td><td>{100 * oee['availability']:.1f}%</td>" \
           f"<td>{100 * oee['performance']:.1f}%</td>" in page
    assert f"twin simulate --days 1 --config {ROBOT_ALONE} --json --report {out}" in page
    assert 'mode = &quot;off&quot;' in page and "[cost]" in page and "twin 0.1.0" in page
    assert len(re.findall(r'src="data:image/png;base64,', page)) == 2  # the day's SF and buffer, the still
    assert [p.name for p in tmp_path.iterdir()] == ["day.html"]  # written atomically: no temporary left


# -- the page in a real browser -------------------------------------------------------------------

@pytest.fixture(scope="module")
def browser():
    from browser import NO_BROWSER_VAR, Chromium, executable

    if os.environ.get(NO_BROWSER_VAR) == "1":
        pytest.skip(f"{NO_BROWSER_VAR}=1: no browser expected")
    if executable() is None:
        pytest.fail(f"no Chromium to load the reports in (Debian: apt-get install chromium), or {NO_BROWSER_VAR}=1 "
                    "where none is expected")
    with Chromium() as b:
        yield b


@pytest.fixture(scope="module")
def reports(tmp_path_factory):
    return make_reports(tmp_path_factory.mktemp("reports"))


@pytest.mark.slow
@pytest.mark.ray
@pytest.mark.parametrize("kind", KINDS)
def test_each_report_shows_its_verdict_and_kpis_above_the_fold_in_a_real_browser(browser, reports, kind, tmp_path):
    page = reports[kind]
    seen = browser.load(page)
    assert seen["console_errors"] == []
    assert seen["scripts"] == 0
    assert [u for u in seen["requests"] if not u.startswith("data:")] == [page.resolve().as_uri()]
    assert seen["inner"] == [1280, 800]
    for box in ("verdict", "kpis"):
        b = seen["boxes"][box]
        assert b is not None and b["visible"] and b["height"] > 20, (box, b)
        assert 0 <= b["top"] and b["bottom"] <= 800 and 0 <= b["left"] and b["right"] <= 1280, (kind, box, b)
    assert seen["kpi_overflow"] <= 0, f"the KPI table of {kind} is wider than the page"
    assert "OEE" in seen["kpi_header"] or "OEE %" in seen["kpi_header"], seen["kpi_header"]
    images = seen["images"]
    assert len(images) >= 2 and all(i["complete"] and i["width"] > 0 and i["height"] > 0 for i in images), images
    if kind == "validate":
        assert seen["verdict_text"].startswith("PASS") and "robot" in seen["verdict_text"]
    shot = seen["screenshot"]
    assert shot.startswith(b"\x89PNG") and struct.unpack(">II", shot[16:24]) == (1280, 800)
    (tmp_path / f"report-{kind}.png").write_bytes(shot)


@pytest.mark.slow
def test_report_still_renders_a_fresh_still_of_the_cell(tmp_path):
    out = tmp_path / "day.html"
    run_twin("simulate", "--days", "1", "--config", ROBOT_ALONE, "--report", out, "--report-still", check=True)
    page = out.read_text()
    assert "the cell mid-routine, rendered for this report (seed 0)" in page
    stills = re.findall(r'<section id="still">.*?src="data:image/png;base64,([^"]+)"', page)
    png = base64.b64decode(stills[0])
    assert png.startswith(b"\x89PNG") and struct.unpack(">II", png[16:24]) == (1280, 720)
    assert png != (Path(__file__).resolve().parents[1] / "renders" / "cell.png").read_bytes()
