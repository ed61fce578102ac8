"""geometry.json and `flexlink view`: the drawn arm against the model's own end-effector function, the
page's data and controls in a real (headless) browser, the GIF, and the one-line errors."""
import json
import shutil
import subprocess
import sys

import numpy as np
import pytest
from conftest import ROOT, random_arm

from flexlink.runtime.app.cli import main
from flexlink.runtime.model.geometry import (
    centrelines,
    rigid_centrelines,
    rigid_joints,
    stations,
)
from flexlink.runtime.model.numeric import NumericModel

EPS = np.finfo(float).eps

SCENARIO = """
name = "view_small"
[arm]
hub_inertia = 1.2e-4
[[arm.link]]
length = 0.5
mass_per_length = 0.78
EI = 166.7
modes = 2
tip_mass = 0.01
tip_inertia = 1.2e-4
[[arm.link]]
length = 0.5
mass_per_length = 0.78
EI = 166.7
modes = 2
tip_mass = 2.0
tip_inertia = 0.01
[input]
type = "rigid_inverse_dynamics"
final = [0.785, -0.785]
duration = 0.25
[simulation]
t_final = 0.3
dt = 8e-4
output_dt = 4e-3
"""


def csv_columns(path):
    lines = path.read_text().splitlines()
    data = np.loadtxt(lines[1:], delimiter=",", ndmin=2)
    return {name: data[:, k] for k, name in enumerate(lines[0].split(","))}


def csv_rounding(v):
    """Half a unit in the 10th significant digit of each value: timeseries.csv's ``%.10g``."""
    v = np.abs(np.asarray(v, float))
    return 0.5 * 10.0 ** (np.floor(np.log10(np.maximum(v, 1e-300))) - 9)


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    """One compiled (generated C) run of a short ch2 Ex3-like move, with its view.html."""
    d = tmp_path_factory.mktemp("view")
    f = d / "s.toml"
    f.write_text(SCENARIO)
    assert main(["simulate", str(f), "--out", str(d / "out"), "--backend", "c", "--view"]) == 0
    return d / "out"


@pytest.mark.parametrize("stiffening", [False, True])
def test_centreline_ends_at_the_model_end_effector(stiffening):
    """The last centreline point is NumericModel.end_effector, every link's last point its tip, the
    first point of link i+1 the last of link i; the rigid arm ends at the rigid shadow."""
    rng = np.random.default_rng(7)
    arm = random_arm(rng, (2, 3, 1), geometric_stiffening=stiffening)
    q = 0.05 * rng.normal(size=(40, arm.nq))
    nm = NumericModel(arm)
    C = centrelines(arm, q)
    L = sum(lk.length for lk in arm.links)
    ee = nm.end_effector(q, np.zeros_like(q))[0]
    # round-off: every coordinate is a sum of O(r * points) terms of size <= L; the foreshortening's
    # psi(x) is a sum of 23 Gauss rules against PsiL's 16 panels (both exact to round-off for these
    # entire integrands, but each term of the mode-shape evaluation loses up to ~100 eps in the
    # cosh - cos cancellation of the higher modes): 1e4 eps L covers it with a factor ~10 to spare
    tol = (1e4 if stiffening else 64) * EPS * L
    assert np.abs(C[:, -1, -1] - ee).max() <= tol
    assert np.abs(C[:, :, -1] - nm.tips(q)).max() <= tol
    # the next link starts at this one's tip (its phi(0) is zero up to the shapes' round-off)
    assert np.abs(C[:, 1:, 0] - C[:, :-1, -1]).max() <= tol
    assert np.abs(rigid_joints(arm, q)[:, -1] - nm.shadow(q)).max() <= 16 * EPS * L
    assert C.shape == (40, 3, 24, 2)
    # a point at x of a link lies at distance x along the chord plus the deflection: with the
    # modes at zero the centreline is the rigid arm
    q0 = q.copy()
    q0[:, arm.r:] = 0.0
    assert np.abs(centrelines(arm, q0) - rigid_centrelines(arm, q0)).max() <= 16 * EPS * L


def test_centreline_deflection_is_the_mode_shape_sum():
    """At theta = 0 on one link the centreline is (x, sum_j lam_j phi_j(x)): the modes' own values."""
    rng = np.random.default_rng(3)
    arm = random_arm(rng, (3,))
    lam = np.array([0.01, -0.004, 0.002])
    q = np.concatenate([[0.0], lam])
    C = centrelines(arm, q, points=31)[0, 0]
    x = stations(arm, 31)[0]
    assert np.array_equal(C[:, 0], x)
    assert np.abs(C[:, 1] - lam @ arm.shapes(0)(x)).max() <= 8 * EPS * np.abs(lam).sum() * 1.0
    with pytest.raises(ValueError, match="points"):
        stations(arm, 1)


@pytest.mark.slow  # the module's compiled run (the fixture, ~5-15 s) is paid here
def test_simulate_writes_geometry_json(run_dir):
    geo = json.loads((run_dir / "geometry.json").read_text())
    ts = csv_columns(run_dir / "timeseries.csv")
    C = np.asarray(geo["centreline"])
    assert geo["format"] == "flexlink-geometry/1"
    assert C.shape == (ts["t"].size, 2, 24, 2)
    assert np.array_equal(np.asarray(geo["t"]), np.round(ts["t"], 10))
    # the independent check: the geometry (runtime.model.geometry, the numpy mode shapes) against the
    # generated C end-effector function, in memory: both sum <= 2 links of size L = 0.5 m; the C
    # code's CSE'd expression rounds differently, a few eps per operation: 64 eps x 1 m
    assert json.loads((run_dir / "summary.json").read_text())["backend"] == "c"
    assert geo["ee_mismatch_max"] <= 64 * EPS * 1.0
    # ... and against timeseries.csv: its %.10g rounding plus the file's 1e-10 m rounding (half each)
    for k, col in enumerate(("ee_x", "ee_y")):
        assert np.all(np.abs(C[:, -1, -1, k] - ts[col]) <= csv_rounding(ts[col]) + 0.5e-10 + 4 * EPS)
        assert np.array_equal(np.asarray(geo["tips"])[:, -1, k], C[:, -1, -1, k])
    assert np.array_equal(np.asarray(geo["hubs"]), C[:, :, 0])
    J = np.asarray(geo["rigid"])
    for k, col in enumerate(("shadow_x", "shadow_y")):
        assert np.all(np.abs(J[:, -1, k] - ts[col]) <= csv_rounding(ts[col]) + 0.5e-10 + 4 * EPS)
    # the desired path: the rigid kinematics of the planned quintic (0 -> final in 0.25 s, held)
    des = np.asarray(geo["desired_ee"])
    assert np.abs(des[0] - [1.0, 0.0]).max() <= 1e-10
    end = [0.5 * np.cos(0.785) + 0.5, 0.5 * np.sin(0.785)]
    assert np.abs(des[ts["t"] >= 0.25] - end).max() <= 1e-10
    assert len(geo["links"]) == 2 and len(geo["links"][0]["stations"]) == 24
    assert geo["rows"] == list(range(ts["t"].size))  # every output sample


def test_long_runs_are_strided_in_the_file(tmp_path):
    """More samples than ``max_samples``: evenly strided, first and last kept, ``rows`` naming them."""
    from flexlink.runtime.view.viewer import write_geometry
    arm = random_arm(np.random.default_rng(5), (1, 1))
    t = np.linspace(0.0, 1.0, 101)
    q = 0.01 * np.sin(np.outer(t, np.arange(1, arm.nq + 1)))
    geo = write_geometry(tmp_path, arm, t, q, max_samples=11)
    assert geo["rows"] == list(range(0, 101, 10))
    assert np.array_equal(geo["t"], np.round(t[::10], 10))
    assert np.abs(np.asarray(geo["centreline"]) - centrelines(arm, q[::10])).max() <= 0.5e-10
    assert json.loads((tmp_path / "geometry.json").read_text())["rows"] == geo["rows"]


def test_view_page_is_self_contained(run_dir, tmp_path):
    out = tmp_path / "page.html"
    assert main(["view", str(run_dir), "--out", str(out)]) == 0
    text = out.read_text()
    assert text == (run_dir / "view.html").read_text()  # simulate --view writes the same page
    lower = text.lower()
    for ref in ("http://", "https://", "src=", "@import", "url("):
        assert ref not in lower, ref
    assert "window.flexlink" in text
    data = json.loads(text.split('id="flexlink-data">')[1].split("</script>")[0])
    assert [s["title"] for s in data["series"]] == ["joint torques", "tip deflections"]


def test_view_bad_run_dir_is_one_line_exit_2(run_dir, tmp_path, capsys):
    cases = [tmp_path / "missing", tmp_path]  # no directory; a directory without geometry.json
    (tmp_path / "broken").mkdir()
    (tmp_path / "broken" / "geometry.json").write_text("{not json")
    cases.append(tmp_path / "broken")
    for d in cases:
        before = sorted(p.name for p in tmp_path.rglob("*"))
        assert main(["view", str(d)]) == 2
        err = capsys.readouterr().err
        assert err.startswith("flexlink: RUN_DIR: ") and err.count("\n") == 1, err
        assert sorted(p.name for p in tmp_path.rglob("*")) == before
    assert main(["view", str(run_dir), "--out", str(tmp_path)]) == 2  # --out a directory
    assert capsys.readouterr().err.startswith("flexlink: --out: ")


def test_view_gif(run_dir, tmp_path):
    from PIL import Image
    gif = tmp_path / "a.gif"
    assert main(["view", str(run_dir), "--out", str(tmp_path / "v.html"), "--gif", str(gif),
                 "--magnify", "10"]) == 0
    with Image.open(gif) as im:
        assert im.format == "GIF" and im.n_frames > 20
        first = im.convert("RGB").tobytes()
        im.seek(im.n_frames - 1)
        assert im.convert("RGB").tobytes() != first  # the arm moves
    assert main(["view", str(run_dir), "--magnify", "0.5"]) == 2


def _browser():
    """A headless Chromium driven by selenium, or the one-line reason there is none."""
    try:
        from selenium import webdriver
        from selenium.webdriver.chrome.options import Options
        from selenium.webdriver.chrome.service import Service
    except ImportError:
        return None, "selenium is not installed (pip install '.[view]')"
    browser = shutil.which("chromium") or shutil.which("chromium-browser") or shutil.which("google-chrome")
    driver = shutil.which("chromedriver")
    if not browser or not driver:
        return None, "no chromium and chromedriver on PATH (apt-get install chromium chromium-driver)"
    opts = Options()
    for a in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
              "--window-size=1000,1100"):
        opts.add_argument(a)
    opts.binary_location = browser
    opts.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    return webdriver.Chrome(service=Service(driver), options=opts), None


@pytest.mark.slow
def test_view_in_a_real_browser(run_dir):
    """Headless Chromium loads view.html from disk: no console errors; seek() moves the drawing;
    pose()'s last point is ee_x, ee_y of timeseries.csv at that time to 1e-6 m."""
    d, reason = _browser()
    if d is None:
        pytest.skip(reason)
    try:
        d.get((run_dir / "view.html").resolve().as_uri())
        fl = "return window.flexlink."
        assert d.execute_script(fl + "time()") == 0.0
        canvas = "return document.getElementById('arm').toDataURL()"
        before, pose0 = d.execute_script(canvas), d.execute_script(fl + "pose()")
        ts = csv_columns(run_dir / "timeseries.csv")
        for target in (0.05, 0.1871, 0.3):
            t = d.execute_script(fl + f"seek({target})")
            assert t == d.execute_script(fl + "time()")
            k = int(np.argmin(np.abs(ts["t"] - t)))
            assert abs(ts["t"][k] - t) <= 1e-9  # the page's times are the run's samples
            pose = np.asarray(d.execute_script(fl + "pose()"))
            assert pose.shape == (2, 24, 2)
            assert np.abs(pose[-1, -1] - [ts["ee_x"][k], ts["ee_y"][k]]).max() <= 1e-6
        assert d.execute_script(canvas) != before
        assert not np.allclose(pose, pose0)
        # the magnification slider redraws and is shown; pose() stays at magnification 1
        d.execute_script("var m = document.getElementById('mag'); m.value = '50';"
                         "m.dispatchEvent(new Event('input'));")
        assert d.find_element("id", "mlabel").text == "\u00d750"
        assert np.array_equal(np.asarray(d.execute_script(fl + "pose()")), pose)
        d.find_element("id", "play").click()
        errors = [e for e in d.get_log("browser") if e["level"] == "SEVERE"]
        assert errors == []
    finally:
        d.quit()


def test_view_cli_help_lists_it():
    p = subprocess.run([sys.executable, "-m", "flexlink", "view", "--help"], capture_output=True, text=True, check=False,
                       cwd=ROOT)
    assert p.returncode == 0 and "RUN_DIR" in p.stdout


@pytest.mark.slow  # two short FE runs (Exudyn)
def test_verify_fe_writes_the_fe_beam_beside_the_model(tmp_path):
    """verify-fe's geometry.json: the model's arm and, in ``compare``, the FE beam's nodes; the FE
    beam's last node is comparison.csv's FE end effector, and `flexlink view` draws both."""
    pytest.importorskip("exudyn")
    text = (ROOT / "scenarios" / "ch2_ex3.toml").read_text()
    text = text.replace("t_final = 0.5", "t_final = 0.05").replace("output_dt = 8e-4", "output_dt = 5e-3")
    f = tmp_path / "s.toml"
    f.write_text(text)
    out = tmp_path / "fe"
    assert main(["verify-fe", str(f), "--out", str(out), "--elements", "2"]) == 0
    geo = json.loads((out / "geometry.json").read_text())
    cmp_ = csv_columns(out / "comparison.csv")
    (fe,) = geo["compare"]
    nodes = np.asarray(fe["centreline"])
    summary = json.loads((out / "summary.json").read_text())
    ne = summary["fe_elements"]
    per_link = {"linear": ne + 1, "quadratic": 2 * ne + 1}[summary["fe_element"]]  # a 3-node element's mid node
    assert summary["fe_element"] == "quadratic"  # verify-fe's default
    assert fe["label"] == f"FE beam ({ne} elements per link)" and nodes.shape == (cmp_["t"].size, 2, per_link, 2)
    for k, col in enumerate(("ee_x_fe", "ee_y_fe")):  # the same sensor data, both files rounded
        assert np.all(np.abs(nodes[:, -1, -1, k] - cmp_[col]) <= csv_rounding(cmp_[col]) + 0.5e-10 + 4 * EPS)
    C = np.asarray(geo["centreline"])
    for k, col in enumerate(("ee_x_model", "ee_y_model")):
        assert np.all(np.abs(C[:, -1, -1, k] - cmp_[col]) <= csv_rounding(cmp_[col]) + 0.5e-10 + 4 * EPS)
    assert np.abs(nodes[:, 0, 0]).max() <= 1e-9  # the FE beam starts at the base
    page = tmp_path / "fe.html"
    assert main(["view", str(out), "--out", str(page)]) == 0
    assert "FE beam" in page.read_text()
