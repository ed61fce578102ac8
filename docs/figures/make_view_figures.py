"""The viewer's figures in docs/figures/ and the README's GIF: simulate ch2 Example 3 and ch6 t_f = 4
(IMC), write their pages, screenshot them in headless Chromium (selenium; the `view` extra and Debian's
chromium + chromium-driver), and draw ch2 Example 3 as a GIF.

    python docs/figures/make_view_figures.py [WORK_DIR]
"""
import shutil
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from runtime.app.cli import main  # noqa: E402
from runtime.app.view import write_gif  # noqa: E402

FIG = ROOT / "docs" / "figures"
# (scenario, figure name, time shown (s), deflection magnification)
SHOTS = [("ch2_ex3", "view_ch2_ex3.png", 0.3, 5), ("ch6_tf4", "view_ch6_tf4_imc.png", 1.0, 1)]


def screenshot(page: Path, png: Path, t: float, mag: int) -> None:
    from selenium import webdriver
    from selenium.webdriver.chrome.options import Options
    from selenium.webdriver.chrome.service import Service
    opts = Options()
    for a in ("--headless=new", "--no-sandbox", "--disable-gpu", "--window-size=1000,1120",
              "--hide-scrollbars"):
        opts.add_argument(a)
    opts.binary_location = shutil.which("chromium")
    d = webdriver.Chrome(service=Service(shutil.which("chromedriver")), options=opts)
    try:
        d.get(page.resolve().as_uri())
        d.execute_script(f"var m = document.getElementById('mag'); m.value = '{mag}';"
                         "m.dispatchEvent(new Event('input')); window.flexlink.seek(arguments[0]);", t)
        d.save_screenshot(str(png))
    finally:
        d.quit()


def run() -> None:
    work = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(tempfile.mkdtemp(prefix="flexlink-view-"))
    for name, fig, t, mag in SHOTS:
        out = work / name
        assert main(["simulate", str(ROOT / "scenarios" / f"{name}.toml"), "--out", str(out), "--view"]) == 0
        screenshot(out / "view.html", FIG / fig, t, mag)
        print(f"wrote {FIG / fig}")
    gif = write_gif(work / "ch2_ex3", FIG / "ch2_ex3.gif", magnification=5)
    print(f"wrote {gif} ({gif.stat().st_size / 1e3:.0f} kB)")


if __name__ == "__main__":
    run()
