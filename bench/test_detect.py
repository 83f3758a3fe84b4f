"""The whole ``Detector.detect`` (frame upload, every stage, results back on the host), for
each preset, working size and backend; see ``conftest.py``. Its median gives the update
rate of the thesis's Table 4.1 and the frame time of eq. 5.1.

After timing, the VP is checked against the rendered truth and, for Warp, against the
OpenCV/numpy reference's VP. pytest-benchmark group: ``detect``.
"""

STAGE_KIND = "detect"


def test_detect(run_case, preset, size, backend, stage):
    case = run_case(preset, size, backend, stage)  # raises AssertionError when the VP is wrong
    assert case.stage == "detect" and case.info["work"] == [int(v) for v in size.split("x")]
