"""The conftest's kernel fixture (tests/conftest.py, BOTH_KERNELS): a test in this folder runs once per
kernel with COSIM_KERNEL set, its runs (System.run's default) on that kernel; a test marked one_kernel
runs once, in the environment as it is."""

from __future__ import annotations

import os

import pytest
from kernel_runs import all_c_loop

from cosim.master.system import System

from conftest import KERNEL_VARIABLE, KERNELS


def test_each_test_here_runs_once_per_kernel_and_its_runs_on_it(request, master_kernel, tmp_path, fmu_dir):
    assert master_kernel in KERNELS and request.node.callspec.params["master_kernel"] == master_kernel
    assert os.environ[KERNEL_VARIABLE] == master_kernel
    with System.load(all_c_loop(tmp_path, fmu_dir)) as system:
        assert system.run(0.01, inputs={"position_ref": 0.001}).kernel == master_kernel


@pytest.mark.one_kernel
def test_a_test_marked_one_kernel_runs_once_as_the_environment_is(request, master_kernel):
    assert master_kernel is None and not hasattr(request.node, "callspec")
