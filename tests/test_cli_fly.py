"""``vpaccel fly`` through its module's ``run()`` (cli.py registers it): a short flight, the
JSON line, the files it writes, errors that name the option, a light import."""

import json
import subprocess
import sys

import numpy as np
import pytest

from vpaccel import cli_fly
from vpaccel.sim.flight import LOG_COLUMNS, read_csv
from vpaccel.sim.plots import have_matplotlib


def parse(argv):
    """``vpaccel fly``'s arguments as the real command line parses them (cli.build_parser)."""
    from vpaccel.cli import build_parser

    return build_parser().parse_args(["fly", *argv])


SHORT = ["--distance", "0.6", "--speed", "0.5", "--resolution", "160x90", "--device", "cpu", "--seed", "7"]


def test_fly_json_and_outputs(tmp_path, capsys):
    out = tmp_path / "run"
    assert cli_fly.run(parse(SHORT + ["--json", "--out", str(out), "--gusts"])) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    s = json.loads(lines[-1])
    for key in ("max_abs_x_m", "max_abs_y_m", "rms_y_m", "reached_end", "wall_contact", "frames", "seed"):
        assert key in s
    assert s["seed"] == 7 and s["reached_end"] is True and s["wall_contact"] is False and s["gusts"] is True
    log = read_csv(out / "flight.csv")
    assert list(log) == list(LOG_COLUMNS) and len(log["t_s"]) == s["frames"]
    assert np.abs(log["y_m"]).max() == pytest.approx(s["max_abs_y_m"], abs=1e-4)
    saved = json.loads((out / "summary.json").read_text())
    assert saved["summary"] == s and saved["config"]["resolution"] == "160x90"
    if have_matplotlib():
        for name in ("trajectory.png", "vp.png"):
            assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_fly_text_output(capsys):
    assert cli_fly.run(parse(SHORT + ["--controller", "thesis", "--dynamics", "newton-euler"])) == 0
    text = capsys.readouterr().out
    assert "thesis controller, newton-euler dynamics" in text and "max |y|" in text and "ended: goal" in text


@pytest.mark.parametrize("argv,option", [
    (["--speed", "-1"], "--speed"),
    (["--distance", "0"], "--distance"),
    (["--resolution", "huge"], "--resolution"),
    (["--latency-ms", "10", "--frame-ms", "40"], "--latency-ms"),
    (["--corridor", "tunnel"], "--corridor"),
])
def test_fly_errors_name_the_option(argv, option):
    with pytest.raises(ValueError, match=option):
        cli_fly.run(parse(SHORT + argv))


def test_module_is_light():
    """HELP, add_arguments and run import nothing heavy until run() is called."""
    # run the module's file alone (the package's __init__ is the lead's to make light)
    src = cli_fly.__file__
    code = f"import sys, runpy; runpy.run_path({src!r}); " \
           "print(sorted(k for k in ('warp', 'cv2', 'numpy', 'scipy') if k in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"
    assert isinstance(cli_fly.HELP, str) and callable(cli_fly.add_arguments) and callable(cli_fly.run)


def test_regression_second_flight_into_the_same_folder_needs_force(tmp_path, capsys):
    """Regression (hostile s7 #2): `fly --out DIR` twice overwrote the first flight's files."""
    out = tmp_path / "run"
    out.mkdir()
    (out / "flight.csv").write_text("an earlier flight")
    with pytest.raises(ValueError, match="--out.*flight.csv.*exists.*--force"):  # refused before flying
        cli_fly.run(parse(SHORT + ["--out", str(out), "--no-plots"]))
    assert (out / "flight.csv").read_text() == "an earlier flight"
    assert cli_fly.run(parse(SHORT + ["--out", str(out), "--no-plots", "--force"])) == 0
    assert (out / "flight.csv").read_text() != "an earlier flight"
    (tmp_path / "file").write_text("x")
    with pytest.raises(ValueError, match="--out.*not a folder"):
        cli_fly.run(parse(SHORT + ["--out", str(tmp_path / "file")]))
    with pytest.raises(ValueError, match="--out.*empty"):
        cli_fly.run(parse(SHORT + ["--out", ""]))
