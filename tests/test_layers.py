"""The layers import one way: predictors ← sim ← tracker ← pushtrack (docs/design.md §Layers).

Each package's every module is imported in a fresh interpreter, and what ends up in sys.modules is checked.
"""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

# package → the packages it must never import (directly or through anything it imports)
FORBIDDEN = {
    "predictors": {"sim", "tracker", "pushtrack", "pybullet", "viser", "cv2"},
    "sim": {"tracker", "pushtrack", "viser"},
    "tracker": {"pushtrack", "viser", "pybullet"},
}

PROBE = """
import importlib, json, pkgutil, sys
package = importlib.import_module(sys.argv[1])
for info in pkgutil.walk_packages(package.__path__, package.__name__ + "."):
    if not info.name.endswith(".__main__"):  # running the program is not importing it
        importlib.import_module(info.name)
print(json.dumps(sorted({name.split(".")[0] for name in sys.modules})))
"""


@pytest.mark.parametrize("package", sorted(FORBIDDEN))
def test_a_layer_imports_nothing_above_it(package):
    out = subprocess.run([sys.executable, "-c", PROBE, package], capture_output=True, text=True, check=True)
    imported = set(json.loads(out.stdout))
    assert package in imported
    assert not imported & FORBIDDEN[package], f"{package} pulls in {sorted(imported & FORBIDDEN[package])}"


def test_the_probe_sees_an_upward_import():
    """The same probe on the application finds the layers below it: it would catch an upward import."""
    out = subprocess.run([sys.executable, "-c", PROBE, "pushtrack"], capture_output=True, text=True, check=True)
    assert {"predictors", "tracker", "viser"} <= set(json.loads(out.stdout))
