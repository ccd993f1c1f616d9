"""The Python module against the command line tool: the same inputs and seeds
give the same numbers bit for bit (the CLI's float32 files against the
module's arrays cast to float32), options are checked by the same code, and
Ctrl-C stops a long call keeping its best result."""
import json
import os
import signal
import subprocess
import threading
import time

import numpy as np
import pytest

# FFTW's estimate plans in this process and the CLI's alike: a measured plan
# may pick another algorithm, with other rounding, in one of them.
os.environ["IIC_FFTW_PLANNER"] = "estimate"
import iic  # noqa: E402

IIC = os.environ.get("IIC_EXE", "build/bin/iic")
ENV = dict(os.environ)


def run_cli(*args):
    subprocess.run([IIC, *args], check=True, env=ENV, stdout=subprocess.DEVNULL)


@pytest.fixture(scope="module")
def simulated(tmp_path_factory):
    """`iic simulate` of a 32 px F: frames.tiff, truth.tiff, autocorr_true.tiff."""
    d = tmp_path_factory.mktemp("sim")
    cfg = d / "sim.yaml"
    cfg.write_text("simulate:\n  object: latin-F\n  size: 32\n  subimage: 64\n  tiles: [2, 2]\n"
                   "  frames: 3\n  photons: 200\n  seed: 5\n")
    run_cli("simulate", "--config", str(cfg), "--out", str(d / "out"))
    return d / "out"


def test_version_and_objects():
    assert iic.__version__
    assert "latin-F" in iic.glyph_names()
    g = iic.glyph("latin-F", 32)
    assert g.shape == (32, 32) and g.dtype == np.float64 and g.max() == pytest.approx(1.0)


def test_front_end_equals_the_cli_from_files_and_from_arrays(simulated, tmp_path):
    frames = str(simulated / "frames.tiff")
    run_cli("autocorr", "--frames", frames, "--subimage", "64", "--fft-plan", "estimate", "--threads", "1",
            "--out", str(tmp_path / "fe"))
    cli_ac = iic.read_image(str(tmp_path / "fe" / "autocorr.tiff"))
    cli_ps = iic.read_image(str(tmp_path / "fe" / "power_spectrum.tiff"))
    from_paths = iic.autocorrelation([frames], subimage=64, threads=1)
    assert from_paths["frames"] == 3 and from_paths["subimages"] == 12
    assert np.array_equal(from_paths["autocorr"].astype(np.float32), cli_ac.astype(np.float32))
    assert np.array_equal(from_paths["power_spectrum"].astype(np.float32), cli_ps.astype(np.float32))
    # The same frames as an array (what a notebook holds after its own reading).
    stack = iic.simulate(iic.read_image(str(simulated / "truth.tiff")), subimage=64, tiles=(2, 2), frames=3,
                         photons=200, seed=5)
    assert stack.shape == (3, 128, 128)
    from_array = iic.autocorrelation(stack.astype(np.uint16), subimage=64, threads=1)
    assert np.array_equal(from_array["autocorr"], from_paths["autocorr"])


def test_reconstruct_equals_the_cli_for_hio_and_dip(simulated, tmp_path):
    ac_path = str(simulated / "autocorr_true.tiff")
    out = tmp_path / "rec"
    run_cli("reconstruct", "--autocorr", ac_path, "--method", "both", "--seed", "3", "--threads", "1",
            "--set", "dip.iterations=25", "--set", "dip.ensemble=1", "--set", "hio.iterations=300",
            "--out", str(out))
    res = iic.reconstruct(iic.read_image(ac_path), method="both", seed=3, threads=1,
                          dip={"iterations": 25, "ensemble": 1}, hio={"iterations": 300})
    for m in ("hio", "dip"):
        cli = iic.read_image(str(out / f"recon_{m}.tiff")).astype(np.float32)
        assert np.array_equal(res["methods"][m]["image"].astype(np.float32), cli), m
    summary = json.loads((out / "summary.json").read_text())
    assert res["summary"]["methods"]["hio"]["data_error"] == pytest.approx(
        summary["methods"]["hio"]["data_error"], rel=1e-12)
    trace = res["methods"]["dip"]["trace"]
    assert len(trace["iter"]) == 25 and np.all(np.isfinite(trace["loss"]))


def test_scoring_against_a_truth(simulated):
    truth = iic.read_image(str(simulated / "truth.tiff"))
    ac = iic.read_image(str(simulated / "autocorr_true.tiff"))
    res = iic.reconstruct(ac, method="hio", seed=0, truth=truth)
    err = res["summary"]["methods"]["hio"]["registered_error"]
    assert err == pytest.approx(iic.register(res["methods"]["hio"]["image"], truth)["error"], rel=1e-9)
    # register: a shifted 180-degree twin is the same object.
    twin = np.roll(truth[::-1, ::-1], (2, -3), axis=(0, 1))
    reg = iic.register(np.pad(twin, 4), truth)
    assert reg["error"] < 1e-6 and reg["twin"]  # the truth file is float32


def test_conditioning_returns_the_estimate_mask_and_report(simulated):
    ac = iic.read_image(str(simulated / "autocorr_true.tiff"))
    conditioned, mask, report = iic.condition(ac)
    assert conditioned.shape == mask.shape and conditioned.shape[0] % 2 == 1
    assert isinstance(report, dict) and "object_extent" in json.dumps(report)
    assert set(np.unique(mask)) <= {0.0, 1.0}


def test_bad_options_raise_value_errors_naming_the_key(simulated):
    ac = iic.read_image(str(simulated / "autocorr_true.tiff"))
    with pytest.raises(ValueError, match=r"dip\.lr"):
        iic.reconstruct(ac, method="dip", dip={"lr": -1.0})
    with pytest.raises(ValueError, match=r"iterations"):  # the closest key is suggested
        iic.reconstruct(ac, method="hio", hio={"iteratons": 10})
    with pytest.raises(ValueError, match=r"method"):
        iic.reconstruct(ac, method="gerchberg")
    with pytest.raises(ValueError, match=r"not an autocorrelation"):
        iic.reconstruct(iic.read_image(str(simulated / "truth.tiff"))[:, :31], method="hio")
    with pytest.raises(ValueError, match=r"2-D"):
        iic.reconstruct(np.zeros(5))


def test_ctrl_c_raises_interrupted_with_the_best_result(simulated):
    ac = iic.read_image(str(simulated / "autocorr_true.tiff"))
    before = signal.getsignal(signal.SIGINT)
    timer = threading.Timer(1.5, os.kill, (os.getpid(), signal.SIGINT))
    timer.start()
    with pytest.raises(iic.Interrupted) as caught:
        iic.reconstruct(ac, method="dip", threads=1, dip={"iterations": 100000, "patience": 0, "ensemble": 1})
    timer.cancel()
    assert isinstance(caught.value, KeyboardInterrupt)
    kept = caught.value.result["methods"]["dip"]["image"]
    assert kept.max() > 0 and np.all(np.isfinite(kept))
    assert caught.value.result["summary"]["interrupted"]
    assert signal.getsignal(signal.SIGINT) is before  # Python's own handler is back


def test_long_calls_release_the_gil(simulated):
    ac = iic.read_image(str(simulated / "autocorr_true.tiff"))
    t = threading.Thread(target=iic.reconstruct, args=(ac,),
                         kwargs=dict(method="dip", threads=1, dip={"iterations": 60, "ensemble": 1}))
    t.start()
    ticks = 0
    while t.is_alive():  # with the GIL held by the call this loop could not run until it ended
        ticks += 1
        time.sleep(0.002)
    t.join()
    assert ticks > 10


FIG6 = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "configs", "scenes", "fig6.yaml")


def test_imaging_operator_equals_the_cli():
    cli = subprocess.run([IIC, "resolution", "--config", FIG6, "--json"], check=True, env=ENV,
                         capture_output=True, text=True).stdout
    expected = json.loads(cli)
    from_file = iic.resolution(FIG6)
    assert from_file == expected
    scene = {"wavelength": 532.0e-9, "pupil_magnification": 0.11588, "sensor_extent": [8.3065e-4, 8.3065e-4],
             "subimage_px": [449, 449], "t": [-0.78, 0.0, 0.86], "pose_deg": [-27.9, 0.0, 0.0]}
    assert iic.resolution(scene)["dx_m"] == pytest.approx(expected["dx_m"], rel=1e-12)
    with pytest.raises(ValueError, match=r"scene\.wavelenght|wavelength"):
        iic.resolution({"wavelenght": 532e-9})
    # The reference point maps to the origin; to first order the map is linear.
    uv = iic.map_points(FIG6, np.array([[0.0, 0.0], [1e-3, 0.0], [-1e-3, 0.0]]), first_order=True)
    assert np.allclose(uv[0], 0.0) and np.allclose(uv[1], -uv[2]) and abs(uv[1, 0]) > 0
    pred = iic.predict(FIG6, iic.glyph("latin-F", 32), pitch=200e-6)
    assert pred["image"].ndim == 2 and pred["image"].sum() > 0
    with pytest.raises(ValueError, match="pitch"):
        iic.predict(FIG6, iic.glyph("latin-F", 32), pitch=0.0)


def test_the_docs_example_runs_as_written(tmp_path):
    """docs/python.md's notebook block, in a temporary folder (needs matplotlib)."""
    pytest.importorskip("matplotlib")
    doc = open(os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "docs", "python.md")).read()
    block = doc.split("```python\n", 1)[1].split("```", 1)[0]
    cwd = os.getcwd()
    os.chdir(tmp_path)
    try:
        exec(compile(block, "docs/python.md", "exec"), {})
    finally:
        os.chdir(cwd)
    assert (tmp_path / "python_example.png").stat().st_size > 1000
