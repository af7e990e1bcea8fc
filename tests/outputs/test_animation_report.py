"""Issue 11: the animation's frames, and report.html in a real headless browser."""

import io
import os
import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from quadmpc.outputs.animation import BODY_COLOR, AnimationSettings, animate, frame_indices
from quadmpc.cli import main
from quadmpc.scenarios import builtin, simulate
from quadmpc.validation import ConfigError


def _frames(path: Path):
    from PIL import Image, ImageSequence

    return [np.asarray(f.convert("RGB")) for f in ImageSequence.Iterator(Image.open(path))]


def test_frame_times_follow_fps_speed_and_window():
    t = np.arange(0, 100.0, 0.1)
    idx = frame_indices(t, AnimationSettings(fps=10, speed=2.0, start=10.0, end=20.0))
    assert len(idx) == 51 and t[idx[0]] == pytest.approx(10.0) and t[idx[-1]] == pytest.approx(20.0)
    with pytest.raises(ConfigError, match="--end"):
        AnimationSettings(start=5.0, end=4.0)


@pytest.mark.slow
def test_the_drawn_body_moves_along_the_logged_path(tmp_path):
    """Seen from above (x right, y up), the body's pixel centroid in each frame is an affine
    image of the logged x, y at that frame's time."""
    scenario = builtin("circle").with_(duration=20.0)
    result = simulate(scenario)
    settings = AnimationSettings(fps=2, elevation=90.0, azimuth=-90.0, dpi=60)
    path, n = animate({"circle": (result.log, scenario.params)}, tmp_path / "a.gif", settings,
                      progress=False)
    frames = _frames(path)
    assert len(frames) == n == 40 and frames[0].shape == (288, 384, 3)  # t = 0 .. 19.5 s
    magenta = np.array([int(BODY_COLOR[i:i + 2], 16) for i in (1, 3, 5)])
    centroids = []
    for f in frames:
        rows, cols = np.nonzero(np.all(np.abs(f.astype(int) - magenta) < 40, axis=2))
        assert rows.size > 5, "the body is not drawn"
        centroids.append((cols.mean(), rows.mean()))
    centroids = np.array(centroids)
    logged = result.log.state[frame_indices(result.log.t, settings), 6:8]
    assert np.corrcoef(centroids[:, 0], logged[:, 0])[0, 1] > 0.99   # x to the right
    assert np.corrcoef(centroids[:, 1], logged[:, 1])[0, 1] < -0.99  # y up (rows go down)


@pytest.mark.slow
def test_animate_command_writes_a_video(tmp_path, capsys):
    out = tmp_path / "v.gif"
    assert main(["animate", "hover", "--out", str(out), "--end", "2", "--fps", "5",
                 "--quiet"]) == 0
    assert len(_frames(out)) == 11 and "11 frames" in capsys.readouterr().out
    assert main(["animate", "hover", "--out", str(tmp_path / "v.avi")]) == 2


def test_animate_writes_an_mp4_by_default(tmp_path, monkeypatch, capsys):
    """MP4 is the default: a real ISO media file (``ftyp`` box, H.264), as many frames as
    asked, of the size drawn, with the body in them."""
    import imageio_ffmpeg

    monkeypatch.chdir(tmp_path)
    assert main(["animate", "circle", "--end", "2", "--fps", "5", "--quiet"]) == 0
    out = tmp_path / "quadmpc-out" / "animation.mp4"
    assert "11 frames" in capsys.readouterr().out
    head = out.read_bytes()[:12]
    assert head[4:8] == b"ftyp" and out.stat().st_size > 10_000
    frames, _ = imageio_ffmpeg.count_frames_and_secs(str(out))
    assert frames == 11
    reader = imageio_ffmpeg.read_frames(str(out))
    meta = next(reader)
    first = np.frombuffer(next(reader), np.uint8).reshape(meta["size"][1], meta["size"][0], 3)
    reader.close()
    magenta = np.array([int(BODY_COLOR[i:i + 2], 16) for i in (1, 3, 5)])
    assert np.all(np.abs(first.astype(int) - magenta) < 40, axis=2).sum() > 5  # the body


@pytest.fixture(scope="module")
def compared(tmp_path_factory):
    out = tmp_path_factory.mktemp("cmp")
    assert main(["compare", "circle-disturbed", "--controllers", "lpv-mpc,lpv-mpc-of",
                 "--out", str(out), "--workers", "1", "--quiet"]) == 0
    return out


@pytest.mark.slow
def test_animate_a_comparison_side_by_side(compared, tmp_path):
    out = tmp_path / "c.gif"
    assert main(["animate", "circle-disturbed", "--compare", str(compared), "--out", str(out),
                 "--end", "1", "--fps", "4", "--quiet"]) == 0
    frames = _frames(out)
    assert len(frames) == 5 and frames[0].shape[1] == 2 * 512  # two panels of 6.4 in at 80 dpi


def _browser():
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    driver = shutil.which("chromedriver")
    if not (chromium and driver):
        missing = "headless Chromium not installed (apt-get install chromium chromium-driver)"
        if os.environ.get("CI"):  # CI must open the report, never be green without it
            pytest.fail(missing + "; CI is set, so this fails instead of skipping")
        pytest.skip(missing)
    from selenium import webdriver  # a [test] extra
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    for arg in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
                "--no-first-run", "--disable-background-networking",
                "--disable-component-update", "--disable-sync", "--use-angle=swiftshader",
                "--enable-unsafe-swiftshader", "--window-size=1280,2000"):
        options.add_argument(arg)
    options.binary_location = chromium
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    return webdriver.Chrome(service=Service(driver), options=options)


@pytest.mark.slow
def test_the_report_opens_in_a_headless_browser(compared, tmp_path):
    from PIL import Image

    page = compared / "report.html"
    html = page.read_text()
    external = re.findall(r'<(?:script|link|img|iframe)\b[^>]*\b(?:src|href)="https?:', html)
    assert not external and not re.findall(r"<script\b[^>]*\bsrc=", html)  # all embedded
    figures = sorted((compared / "figures").glob("*.png"))
    browser = _browser()
    try:
        browser.get(page.resolve().as_uri())
        browser.implicitly_wait(5)
        assert browser.find_element("css selector", "table.verdict")
        headings = [h.text for h in browser.find_elements("css selector", "h2")]
        assert headings[0] == "Verdict"
        shown = browser.find_elements("css selector", "img.figure")
        assert len(shown) == len(figures) > 0
        plot = browser.find_element("id", "path3d")
        assert browser.find_elements("css selector", "#path3d canvas")
        pixels = np.asarray(Image.open(io.BytesIO(plot.screenshot_as_png)).convert("L"), float)
        assert pixels.std() > 5.0, "the 3-D plot is blank"
        browser.save_screenshot(str(tmp_path / "report.png"))
        errors = [e for e in browser.get_log("browser") if e["level"] == "SEVERE"]
        assert not errors, errors
    finally:
        browser.quit()
    assert (tmp_path / "report.png").stat().st_size > 10_000


def test_report_command_for_a_campaign_folder(tmp_path):
    from quadmpc.experiments.campaign import campaign_from_table
    from quadmpc.experiments.sweep import sweep

    table = {"name": "r", "seeds": 1, "duration": 2.0,
             "grid": {"controller": ["lqr", "se3"], "scenario": ["hover"]}}
    sweep(campaign_from_table(table), tmp_path, workers=1, progress=False)
    text = (tmp_path / "report.html").read_text()
    assert text.index("Verdict") < text.index("Campaign summary") < text.index("Figures")
    assert main(["report", str(tmp_path / "nowhere")]) == 2
