"""Open a report the way a reader would: headless Chromium renders it, takes a screenshot
and says how many of its embedded images decoded. Exits 1 if any image failed.

    python benchmarks/report_screenshot.py jackdem-out/run/report.html [--png shot.png]

Needs Chromium (Debian: apt-get install chromium).
"""
import argparse
import re
import shutil
import subprocess
import sys
from pathlib import Path

if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("report")
    parser.add_argument("--png", default=None, help="screenshot file (default: beside it)")
    args = parser.parse_args()
    browser = shutil.which("chromium") or shutil.which("chromium-browser")
    if not browser:
        sys.exit("chromium not found: apt-get install chromium")
    page = Path(args.report).resolve()
    png = Path(args.png or page.with_suffix(".png")).resolve()
    common = [browser, "--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars",
              "--virtual-time-budget=5000"]
    dom = subprocess.run(common + ["--dump-dom", page.as_uri()], capture_output=True,
                         text=True, timeout=120).stdout
    subprocess.run(common + ["--window-size=1200,5000", f"--screenshot={png}", page.as_uri()],
                   capture_output=True, timeout=120)
    total = re.search(r'data-images="(\d+)"', dom)
    loaded = re.search(r'data-images-loaded="(\d+)"', dom)
    external = re.findall(r'(?:src|href)="(https?:[^"]+)"', dom)
    if not (total and loaded):
        sys.exit("the page did not report its images (no data-images attribute)")
    print(f"{page}: {loaded.group(1)}/{total.group(1)} images loaded, {len(external)} external "
          f"references; screenshot {png} ({png.stat().st_size if png.exists() else 0} bytes)")
    sys.exit(0 if total.group(1) == loaded.group(1) and not external else 1)
