"""``mjxgrasp review --web``: rerun's web viewer, opened in a real headless browser, draws the recording.

Needs Debian's ``chromium`` and ``chromium-driver`` (``.ci/run`` installs them) and selenium; the
browser has no GPU, so the viewer draws with Chromium's software rasteriser (SwiftShader).
"""

from __future__ import annotations

import io
import shutil
import socket
import subprocess
import sys
import time

import numpy as np
import pytest

webdriver = pytest.importorskip("selenium.webdriver")
pytest.importorskip("pyarrow")
pytest.importorskip("matplotlib")

from PIL import Image                                             # noqa: E402

from mjxgrasp import cli                                          # noqa: E402
from mjxgrasp.jobs.run import label                               # noqa: E402
from mjxgrasp.log.review import OUTCOME_COLORS                    # noqa: E402
from mjxgrasp.review import viewer                                # noqa: E402
from mjxgrasp.review.plots import outcome_name                    # noqa: E402

CHROMIUM, DRIVER = shutil.which("chromium"), shutil.which("chromedriver")
pytestmark = pytest.mark.skipif(not (CHROMIUM and DRIVER), reason="Debian's chromium and chromium-driver are needed")
#: Chromium as root without a display or a GPU, kept off the (closed) network.
BROWSER_FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--enable-unsafe-swiftshader", "--use-angle=swiftshader",
                 "--disable-quic", "--no-first-run", "--disable-background-networking", "--disable-component-update",
                 "--disable-sync", "--window-size=1400,900")
#: Seconds the viewer gets to load the wasm, stream the recording and draw it (about 20 on 2 cores).
DRAW_TIMEOUT = 120


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _pixels_of(png: bytes, rgb, tolerance: int = 12) -> int:
    """Pixels of the screenshot within ``tolerance`` of the colour ``rgb`` in every channel."""
    image = np.asarray(Image.open(io.BytesIO(png)).convert("RGB"), np.int32)
    return int(np.count_nonzero(np.all(np.abs(image - np.asarray(rgb)) <= tolerance, axis=-1)))


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    job = {"candidates": 4, "scenes": [{"seeds": [3, 5], "objects": 3, "support": "tray"}],
           "grippers": [{"kind": "suction", "diameter": 0.03}], "sources": [{"kind": "boxes"}]}
    dataset = label(job, tmp_path_factory.mktemp("web") / "job", backend="mujoco", workers=1)
    path = dataset.path / "review.rrd"
    assert cli.main(["review", str(dataset.path), "--save", str(path)]) == 0
    return path, dataset


def _outcomes(dataset) -> set:
    table = dataset.table()
    return {outcome_name(label, reason) for label, reason in zip(table.column("label").to_pylist(),
                                                                 table.column("reason").to_pylist())}


def test_the_web_viewer_draws_the_review_recording(recording, tmp_path):
    recording, dataset = recording
    outcomes = _outcomes(dataset)
    assert "held" in outcomes and len(outcomes) >= 2
    web, grpc = _free_port(), _free_port()
    server = subprocess.Popen([sys.executable, "-m", "mjxgrasp", "review", str(recording), "--web",
                               "--web-port", str(web), "--grpc-port", str(grpc)],
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = CHROMIUM
    for flag in BROWSER_FLAGS:
        options.add_argument(flag)
    options.add_argument(f"--user-data-dir={tmp_path / 'profile'}")
    browser = None
    try:
        viewer.wait_for_port(web, timeout=60, process=server)
        viewer.wait_for_port(grpc, timeout=60, process=server)
        browser = webdriver.Chrome(service=Service(DRIVER), options=options)
        browser.get(viewer.web_url("localhost", web, grpc))
        deadline = time.monotonic() + DRAW_TIMEOUT
        while time.monotonic() < deadline:
            shot = browser.get_screenshot_as_png()
            drawn = {name: _pixels_of(shot, OUTCOME_COLORS[name]) for name in outcomes}
            if all(n > 200 for n in drawn.values()):                  # every outcome's bars are on the screen
                break
            time.sleep(1.0)
        (tmp_path / "viewer.png").write_bytes(shot)
        assert all(n > 200 for n in drawn.values()), f"pixels of each outcome's colour after {DRAW_TIMEOUT} s: {drawn}"
        absent = {name: _pixels_of(shot, rgb) for name, rgb in OUTCOME_COLORS.items()
                  if name not in outcomes and max(rgb) - min(rgb) > 60}    # colours the viewer's own greys lack
        assert all(n < 50 for n in absent.values()), absent           # and no bars of outcomes the dataset lacks
    finally:
        if browser is not None:
            browser.quit()
        server.terminate()                                    # as a user's kill: the rerun server goes too
        out, _ = server.communicate(timeout=30)
    assert f"serving {recording}" in out and viewer.web_url("localhost", web, grpc) in out
    for port in (web, grpc):                                  # nothing listens any more
        with socket.socket() as s:
            assert s.connect_ex(("127.0.0.1", port)) != 0, f"port {port} still served after the command ended"


def test_web_serving_names_bad_ports(recording):
    recording, _ = recording
    with pytest.raises(ValueError, match="^web_port: expected a TCP port from 1 to 65535, got 0"):
        viewer.serve_web(recording, web_port=0)
    with pytest.raises(ValueError, match="^grpc_port: expected a port other than the web viewer's"):
        viewer.serve_web(recording, web_port=9000, grpc_port=9000)
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        with pytest.raises(ValueError, match=f"^web_port: expected a free TCP port, got {port}, which another"):
            viewer.serve_web(recording, web_port=port, grpc_port=_free_port())
