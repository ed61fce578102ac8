"""The viewer's figures in docs/figures/ and the README's GIF: simulate ch2 Example 3 and ch6 t_f = 4
(IMC), compare ch2 Example 3 with the FE beam (verify-fe, 8 then 16 elements), plan
optimize_flexible, write their pages, screenshot them in headless Chromium (selenium; the `view`
extra and Debian's chromium + chromium-driver), and draw ch2 Example 3 as a GIF.

    python docs/figures/make_view_figures.py [WORK_DIR]
"""
import shutil
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from flexlink.runtime.app.cli import main
from flexlink.runtime.view.viewer import write_gif

FIG = ROOT / "docs" / "figures"
# (command, scenario, its options, figure name, time shown (s), deflection magnification)
SHOTS = [("simulate", "ch2_ex3", ["--view"], "view_ch2_ex3.png", 0.3, 5),
         ("simulate", "ch6_tf4", ["--view"], "view_ch6_tf4_imc.png", 1.0, 1),
         ("verify-fe", "ch2_ex3", ["--elements", "8"], "view_ch2_ex3_fe.png", 0.3, 1),
         ("optimize", "optimize_flexible", ["--quiet"], "view_optimize_flexible.png", 0.5, 1)]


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
    for command, name, options, fig, t, mag in SHOTS:
        out = work / f"{command}_{name}"
        assert main([command, str(ROOT / "scenarios" / f"{name}.toml"), "--out", str(out), *options]) == 0
        if command != "simulate":
            assert main(["view", str(out)]) == 0
        screenshot(out / "view.html", FIG / fig, t, mag)
        print(f"wrote {FIG / fig}")
    gif = write_gif(work / "simulate_ch2_ex3", FIG / "ch2_ex3.gif", magnification=5)
    print(f"wrote {gif} ({gif.stat().st_size / 1e3:.0f} kB)")


if __name__ == "__main__":
    run()
