"""The host-timing harness of the generated C and the README table of ``vrs codegen --check``."""

import subprocess

import numpy as np
import pytest

from vrs_symbolic.codegen.timing import N_DISTINCT, measurements_markdown, time_module_update, timing_source


def _report(timing=None, m4=None):
    steps = [{"name": "host-timing", "status": "skipped", "summary": "libx.a was not built"} if timing is None else
             {"name": "host-timing", "status": "ok", "summary": "", "ns": timing},
             {"name": "m4", "status": "skipped", "summary": "arm-none-eabi-gcc not found"} if m4 is None else
             {"name": "m4", "status": "ok", "summary": "", **m4}]
    return {"prefix": "trk_", "precision": "float", "steps": steps}


def test_the_table_shows_what_was_measured_and_why_not_the_rest():
    text = measurements_markdown(_report({"module_update": 131.4, "module_update_min": 120.2, "module_step": 86.0,
                                          "module_step_min": 85.6},
                                         {"image": {"text": 6536, "data": 100, "bss": 0},
                                          "stack_image_module_update": {"bytes": 808}}))
    assert "| host `trk_module_update`, ns per call (median; fastest) | 131; 120 |" in text
    assert "| host `trk_module_step`, ns per call (median; fastest) | 86; 86 |" in text
    assert "| 6536 / 100 / 0 |" in text and "`trk_module_update` over the image, B | 808 |" in text
    skipped = measurements_markdown(_report())
    assert "not measured: libx.a was not built" in skipped and "not measured: arm-none-eabi-gcc not found" in skipped


def test_the_harness_follows_the_prefix():
    text = timing_source("trk_", 8, 7)
    assert '#include "trk_module.h"' in text and "trk_module_update(" in text and "TRK_OK" in text
    assert "vrs_" not in text and "VRS_" not in text
    assert "#define NG 8" in text and "#define NC 7" in text


def test_the_readme_table_replaces_an_older_one(tmp_path):
    from vrs_symbolic.cli.codegen import _write_measurements

    class Report:
        def __init__(self, ns):
            self.ns = ns

        def as_dict(self):
            return _report({"module_update": self.ns, "module_update_min": self.ns, "module_step": 1.0,
                            "module_step_min": 1.0})

    readme = tmp_path / "README.md"
    readme.write_text("# bundle\n\ntext kept\n")
    _write_measurements(readme, Report(500.0))
    _write_measurements(readme, Report(200.0))
    text = readme.read_text()
    assert text.startswith("# bundle\n\ntext kept\n") and text.count("## Measured by") == 1
    assert "| 200; 200 |" in text and "500" not in text


@pytest.mark.parametrize("kwargs,match", [(dict(calls=0), "calls"), (dict(repeats=102), "repeats"),
                                          (dict(repeats=True), "repeats")])
def test_bad_arguments_are_refused_naming_them(tmp_path, kwargs, match):
    inputs = [np.zeros((N_DISTINCT, 1))] * 8
    with pytest.raises(ValueError, match=match):
        time_module_update(tmp_path, tmp_path / "lib.a", inputs, **kwargs)


@pytest.mark.slow
def test_a_bundle_with_another_prefix_is_timed(tmp_path):
    from vrs_symbolic.codegen import BundleConfig, generate_bundle
    from vrs_symbolic.codegen.timing import closed_loop_inputs

    bundle = generate_bundle(tmp_path / "c", BundleConfig(precision="double", prefix="trk_"))
    subprocess.run(["make", "-C", str(tmp_path / "c"), "lib"], check=True, capture_output=True)
    step = bundle.function("module_step")
    inputs = closed_loop_inputs(step.function, N_DISTINCT, gains=bundle.config.gains, options=bundle.config.options)
    ns = time_module_update(tmp_path / "c", tmp_path / "c" / "build" / "libtrk_bundle.a", inputs, prefix="trk_",
                            calls=2000, repeats=3)
    assert 0 < ns["module_step_min"] <= ns["module_step"] and 0 < ns["module_update_min"] <= ns["module_update"]
