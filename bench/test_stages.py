"""One benchmark per stage of :data:`vpaccel.stages.STAGES` (the thesis's Table 7.1 rows and
the vanishing point), for each preset, working size and backend; see ``conftest.py``.

The state is prepared by a full ``Detector.run`` outside the timed region; the timed call
is the one stage (``Stage.warp`` or ``Stage.reference``, with a device synchronisation on
CUDA); afterwards its product is compared with the OpenCV/numpy twin run on the same
inputs (for the OpenCV backends: at the other thread count) and checked for plausibility
(the VP against the rendered truth). pytest-benchmark group: the stage's name.
"""

STAGE_KIND = "stages"


def test_stage(run_case, preset, size, backend, stage):
    case = run_case(preset, size, backend, stage)  # raises AssertionError when the product is wrong
    assert (case.stage, case.info["work"]) == (stage, [int(v) for v in size.split("x")])
