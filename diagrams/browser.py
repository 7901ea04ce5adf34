"""Open a recorded HTML replay in headless Chromium (Selenium with Debian's chromium and
chromium-driver): its JavaScript errors, its animation's frames, and a screenshot. The browser test
and the README's screenshot both come from here:

  python -m diagrams.browser REPLAY.html SCREENSHOT.png [--at SECONDS]
"""

from __future__ import annotations

import argparse
import shutil
import sys
import time
from pathlib import Path

CHROMIUM = ("chromium", "chromium-browser", "google-chrome")
# As the machine's probe starts it: no first-run, sync or background connections (the network is closed).
FLAGS = ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--use-gl=angle", "--use-angle=swiftshader", "--enable-unsafe-swiftshader")
_FRAMES_JS = """const a = viewer.animator;
return a.actions.map(x => [x.getRoot().name || '', x.getClip().tracks.map(t => [t.name, t.times.length])]);"""


def unavailable() -> str | None:
    """Why no browser can be had here (None where Chromium, ChromeDriver and Selenium are all present)."""
    try:
        import selenium  # noqa: F401
    except ImportError:
        return "selenium is not installed (pip install selenium)"
    if not any(shutil.which(b) for b in CHROMIUM):
        return "no Chromium (apt-get install chromium chromium-driver)"
    if not shutil.which("chromedriver"):
        return "no ChromeDriver (apt-get install chromium-driver)"
    return None


def inspect_replay(html: Path, screenshot: Path | None = None, at: float | None = None,
                   size=(1024, 768), timeout: float = 60.0) -> dict:
    """Load `html` in headless Chromium and wait for Meshcat's animation; return {errors: the console's
    SEVERE entries, tracks: [(track name, frames)], duration}. With `at`, pause the animation at that
    time (s) first; with `screenshot`, save the page as PNG."""
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service
    options = webdriver.ChromeOptions()
    for flag in (*FLAGS, f"--window-size={size[0]},{size[1]}"):
        options.add_argument(flag)
    options.binary_location = next(shutil.which(b) for b in CHROMIUM if shutil.which(b))
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    driver = webdriver.Chrome(service=Service(shutil.which("chromedriver")), options=options)
    try:
        driver.set_page_load_timeout(timeout)
        driver.get(Path(html).resolve().as_uri())
        deadline = time.monotonic() + timeout
        while not driver.execute_script("return typeof viewer !== 'undefined' && viewer.animator.actions.length"):
            if time.monotonic() > deadline:
                raise TimeoutError(f"{html}: no Meshcat animation after {timeout:.0f} s")
            time.sleep(0.2)
        time.sleep(0.5)  # the last commands (camera) after the animation
        if at is not None:
            driver.execute_script("viewer.animator.pause(); viewer.animator.seek(arguments[0]);", float(at))
            time.sleep(0.5)
        tracks = [(f"{root}{name}", n) for root, ts in driver.execute_script(_FRAMES_JS) for name, n in ts]
        duration = driver.execute_script("return viewer.animator.duration")
        if screenshot is not None:
            Path(screenshot).parent.mkdir(parents=True, exist_ok=True)
            if not driver.save_screenshot(str(screenshot)):  # Selenium returns False on an OSError
                raise OSError(f"cannot write the screenshot {str(screenshot)!r}")
        errors = [e["message"] for e in driver.get_log("browser") if e["level"] == "SEVERE"]
    finally:
        driver.quit()
    return {"errors": errors, "tracks": tracks, "duration": duration}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m diagrams.browser", description=__doc__.split("\n\n")[0])
    p.add_argument("html", type=Path, help="a replay written by run_sim.py --record")
    p.add_argument("screenshot", type=Path, help="the PNG to write")
    p.add_argument("--at", type=float, help="pause the animation at this time (s)")
    args = p.parse_args(argv)
    if not args.html.is_file():
        print(f"error: no replay {str(args.html)!r}", file=sys.stderr)
        return 2
    if "meshcat" not in args.html.read_text(errors="replace")[:100_000].lower():
        print(f"error: {str(args.html)!r} is not a Meshcat replay (run_sim.py --record writes one)", file=sys.stderr)
        return 2
    if args.at is not None and not args.at >= 0.0:
        print(f"error: --at must be a time >= 0 s, got {args.at}", file=sys.stderr)
        return 2
    if args.screenshot.is_dir() or any(p.exists() and not p.is_dir() for p in args.screenshot.parents):
        print(f"error: screenshot {str(args.screenshot)!r} is a folder or under a file", file=sys.stderr)
        return 2
    reason = unavailable()
    if reason:
        print(f"error: {reason}", file=sys.stderr)
        return 2
    try:
        r = inspect_replay(args.html, args.screenshot, args.at)
    except Exception as e:  # the page never animated, Chromium failed, the PNG could not be written
        print(f"error: {str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__}", file=sys.stderr)
        return 1
    print(f"{args.screenshot}: {len(r['tracks'])} tracks, {r['duration']} s, {len(r['errors'])} JavaScript errors")
    return 0 if not r["errors"] else 1


if __name__ == "__main__":
    sys.exit(main())
