"""Issue 24, on the target architecture: the module controller built for 32-bit ARM, stepped under
qemu in the toolkit's closed loop (fig10's first 10 s), against the same C built for the host."""

import numpy as np
import pytest

from vrs_symbolic.codegen.arm_loop import arm_toolchain_missing, qemu_module_step

MISSING = arm_toolchain_missing()


@pytest.mark.slow
@pytest.mark.skipif(MISSING is not None, reason=f"32-bit ARM closed loop: {MISSING}")
@pytest.mark.parametrize("precision", ["double", "float"])
def test_fig10s_first_10_s_on_arm_under_qemu_is_the_host_run(precision):
    from vrs_symbolic.codegen.sil import c_module_step
    from vrs_symbolic.sim import plan_run, run_plan

    plan = plan_run("fig10", duration_s=10.0)
    host = run_plan(plan, module_loop="python", module_step=c_module_step(plan.law_options, precision))
    with qemu_module_step(plan.law_options, precision) as step:
        arm = run_plan(plan, module_loop="python", module_step=step)
        calls = step.calls
    assert calls == 9 * host.modules.k_end  # every module, every period, on the ARM build
    assert arm.modules.X.shape == host.modules.X.shape and not arm.diverged
    # the same C from another compiler for another ISA: equal to rounding (FMA contraction may differ)
    tolerance = 1e-9 if precision == "double" else 1e-4
    assert float(np.max(np.abs(arm.modules.X[..., :2] - host.modules.X[..., :2]))) <= tolerance
    assert float(np.max(np.abs(arm.modules.logs["tau"] - host.modules.logs["tau"]))) <= (1e-6 if precision == "double" else 1e-1)


def test_without_the_cross_tools_it_says_which_are_missing(monkeypatch):
    from vrs_symbolic.codegen import arm_loop

    monkeypatch.setattr(arm_loop, "toolchains", lambda: {"armhf_cc": None, "qemu": "/usr/bin/qemu-arm", "make": "make"})
    assert "arm-linux-gnueabihf-gcc not found" in arm_loop.arm_toolchain_missing()
    from vrs_symbolic.symbolic.controllers import LawOptions

    with pytest.raises(RuntimeError, match="arm-linux-gnueabihf-gcc"):
        arm_loop.qemu_module_step(LawOptions(), "double")
    with pytest.raises(ValueError, match="precision"):
        arm_loop.qemu_module_step(LawOptions(), "half")
