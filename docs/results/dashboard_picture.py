r"""Draw the top of a results folder's dashboard page as a PNG, from the folder alone.

    python docs/results/dashboard_picture.py \
        docs/results/traffic-study docs/dashboard-traffic-study.png

The page is built with :func:`dashboards.build.build_dashboard` into a temporary
folder (Plotly inline, so the page needs no network), opened in headless Chromium
through selenium (``/usr/bin/chromium`` and ``/usr/bin/chromedriver``, as
``scripts/install-browser.sh`` installs them), and drawn once every chart has
rendered (``window.dashboardReady``). The viewport is fixed (``--width`` by
``--height`` CSS pixels at a device scale of 1), so the PNG has exactly that size;
it shows the page from its top down to that height. Only the folder's committed
files are read (``runs.csv``, ``summary.csv``, ``comparison.csv``, ``manifest.json``,
``traces/`` when present), so the same folder gives the same page; the PNG bytes may
still differ between machines (fonts, Chromium version).

A page that reports a JavaScript error in the browser console, or that does not
finish drawing within ``--timeout`` seconds, writes no picture and exits non-zero.
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
from pathlib import Path
from typing import Any

from selenium import webdriver
from selenium.common.exceptions import TimeoutException
from selenium.webdriver.chrome.service import Service
from selenium.webdriver.support.ui import WebDriverWait

from dashboards.build import build_dashboard

CHROMIUM = Path("/usr/bin/chromium")
CHROMEDRIVER = Path("/usr/bin/chromedriver")
#: the picture's size (CSS pixels = PNG pixels): the width of the browser tests' window
WIDTH, HEIGHT = 1400, 2600
CHROME_FLAGS = (
    "--headless=new",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-dev-shm-usage",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    "--hide-scrollbars",
    "--force-device-scale-factor=1",
)


def _start_browser(profile: Path, width: int, height: int) -> Any:
    missing = [str(p) for p in (CHROMIUM, CHROMEDRIVER) if not p.exists()]
    if missing:
        raise SystemExit(f"{', '.join(missing)} missing: run scripts/install-browser.sh (as root)")
    opts = webdriver.ChromeOptions()
    opts.binary_location = str(CHROMIUM)
    for flag in CHROME_FLAGS:
        opts.add_argument(flag)
    opts.add_argument(f"--window-size={width},{height}")
    opts.add_argument(f"--user-data-dir={profile}")
    opts.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    return webdriver.Chrome(service=Service(str(CHROMEDRIVER)), options=opts)


def draw(
    results_dir: Path,
    out_png: Path,
    *,
    width: int = WIDTH,
    height: int = HEIGHT,
    timeout_s: float = 300.0,
) -> Path:
    """Write the top ``width`` x ``height`` pixels of ``results_dir``'s page to ``out_png``.

    Raises
    ------
    ValueError
        If ``width``/``height`` are outside 200..10000 or ``timeout_s`` is not positive.
    SystemExit
        If the browser is missing, the page reports a JavaScript error, or it does not
        finish drawing within ``timeout_s``.
    """
    for name, value in (("width", width), ("height", height)):
        if not 200 <= value <= 10000:
            raise ValueError(f"{name} must be in 200..10000 pixels, got {value}")
    if not timeout_s > 0:
        raise ValueError(f"timeout_s must be > 0 seconds, got {timeout_s}")
    work = Path(tempfile.mkdtemp(prefix="espp-picture-"))
    try:
        page = build_dashboard(Path(results_dir), work / "page" / "dashboard.html")
        drv = _start_browser(work / "profile", width, height)
        try:
            # the viewport itself, not the window (whose frame would take some height)
            drv.execute_cdp_cmd(
                "Emulation.setDeviceMetricsOverride",
                {"width": width, "height": height, "deviceScaleFactor": 1, "mobile": False},
            )
            drv.get(page.as_uri())
            try:
                WebDriverWait(drv, timeout_s).until(
                    lambda d: d.execute_script("return window.dashboardReady === true")
                )
            except TimeoutException:
                raise SystemExit(f"{page}: not drawn within {timeout_s:g} s") from None
            errors = [e["message"] for e in drv.get_log("browser") if e["level"] == "SEVERE"]
            if errors:
                raise SystemExit(f"{page}: the page reported errors: {errors}")
            drv.execute_script("window.scrollTo(0, 0)")
            png = drv.get_screenshot_as_png()
        finally:
            drv.quit()
    finally:
        shutil.rmtree(work, ignore_errors=True)
    out_png = Path(out_png)
    out_png.parent.mkdir(parents=True, exist_ok=True)
    tmp = out_png.with_name(out_png.name + ".tmp")
    tmp.write_bytes(png)
    tmp.replace(out_png)
    return out_png


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    ap.add_argument("results_dir", type=Path, help="results folder (runs.csv, ...)")
    ap.add_argument("out_png", type=Path, help="PNG to write (replaced)")
    ap.add_argument("--width", type=int, default=WIDTH, help=f"pixels (default {WIDTH})")
    ap.add_argument("--height", type=int, default=HEIGHT, help=f"pixels (default {HEIGHT})")
    ap.add_argument("--timeout", type=float, default=300.0, help="seconds to wait for drawing")
    args = ap.parse_args(argv)
    try:
        draw(
            args.results_dir,
            args.out_png,
            width=args.width,
            height=args.height,
            timeout_s=args.timeout,
        )
    except ValueError as exc:
        ap.error(str(exc))


if __name__ == "__main__":
    main()
