"""The README's Python examples run as written and make what they say."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

import curvisplat as cs

README = Path(__file__).resolve().parents[1] / "README.md"


@pytest.mark.slow
def test_readme_python_examples_run(tmp_path):
    blocks = re.findall(r"```python\n(.*?)```", README.read_text(encoding="utf-8"), re.S)
    assert len(blocks) >= 2
    for path in cs.datasets.blunt_fin_paths():  # the examples read the files by name
        shutil.copy(path, tmp_path / path.name)
    script = tmp_path / "examples.py"
    script.write_text("\n".join(blocks), encoding="utf-8")
    done = subprocess.run(
        [sys.executable, str(script)], cwd=tmp_path, capture_output=True, text=True, timeout=600
    )
    assert done.returncode == 0, done.stderr[-2000:]
    with Image.open(tmp_path / "fin.png") as im:
        assert im.size == (512, 512)
        rgb = np.asarray(im.convert("RGB"), dtype=float)
    assert (rgb.std(axis=(0, 1)) > 10).all()  # an image, not a blank page
    assert cs.SplatSet.load(tmp_path / "fin.npz").n_points > 80_000
