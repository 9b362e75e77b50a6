"""The solver kernels give the same numbers with numba and as plain Python.

A six-vessel network (an artery bifurcating into two terminal arteries, their paired veins
joining into one vein at the left atrium: two junctions, two tree couplings) runs three short
periods, once compiled and once with ``NUMBA_DISABLE_JIT=1`` in a subprocess (numba reads the
switch at import). The disabled run executes ``model.kernels`` line by line, so a kernel
whose Python semantics differ from its compiled ones (typing, integer division, aliasing)
shows up here. The tolerance allows for the kernels' fused multiply-adds (``FAST``).
"""

import os
import subprocess
import sys

import numpy as np
import pytest

#: Builds the problem and runs it; writes (pressure, flow, area) to the path in argv[2].
CODE = '''
import sys
import numpy as np
import model
from model.network import from_table
from model.solver import simulate

def row(i, name, kind, L, r, parent="", vein=""):
    return {"index": str(i), "name": name, "kind": kind, "length_cm": str(L),
            "radius_cm": str(r), "parent": parent, "paired_vein": vein}

net = from_table([row(0, "A", "artery", 2.0, 1.0), row(1, "D1", "artery", 2.0, 0.7, "A", "W1"),
                  row(2, "D2", "artery", 2.0, 0.6, "A", "W2"), row(3, "V", "vein", 2.0, 1.1),
                  row(4, "W1", "vein", 2.0, 0.75, "V"), row(5, "W2", "vein", 2.0, 0.65, "V")],
                 "parity")
nt = 2048
s = model.preset(sys.argv[1], points_per_cm=2.5, steps_per_period=nt, max_periods=2,
                 convergence_tol_mmhg2=1e12)
t = np.linspace(0.0, 1.0, nt + 1)
k = 8.5 / nt
y = np.zeros((2, 4, nt))  # a resistance and a short exponential memory per tree
sign = np.array([1.0, -1.0, -1.0, 1.0])
y[:, :, 0] = sign * 0.03 / k
y[:, :, 1:40] = (sign * 0.002 / k)[None, :, None] * np.exp(-np.arange(1, 40) / 10.0)
sol = simulate(settings=s, network=net, inflow=80.0 + 60.0 * np.sin(2 * np.pi * t),
               la=6.0 + 2.0 * np.sin(2 * np.pi * t), impulse_responses=y)
np.save(sys.argv[2], np.stack([sol.pressure_mmhg, sol.flow_ml_s, sol.area_cm2]))
'''


def _run(preset: str, path, jit: bool) -> np.ndarray:
    env = {**os.environ, "NUMBA_DISABLE_JIT": "0" if jit else "1"}
    subprocess.run([sys.executable, "-W", "error", "-c", CODE, preset, str(path)], env=env,
                   check=True)
    return np.load(path)


@pytest.mark.parametrize("preset", ["corrected", "reference"])  # characteristic / ghost matching
def test_solver_kernels_match_without_numba(preset, tmp_path):
    compiled = _run(preset, tmp_path / "jit.npy", jit=True)
    python = _run(preset, tmp_path / "python.npy", jit=False)
    assert np.isfinite(compiled).all() and compiled[0].std() > 1.0  # a pulsatile solution
    np.testing.assert_allclose(python, compiled, rtol=1e-10, atol=1e-10)
