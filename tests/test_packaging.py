"""What ``pip install .`` ships: the wheel holds every module of the source tree (so nothing works in a checkout
alone), the scene's URDF and the shipped policies."""

import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SOURCES = {"monopick": "monopick", "kernels": "monopick/kernels", "scenes": "monopick/scenes"}
"""Source folder -> where its files land in the wheel."""


def test_the_wheel_ships_every_module_the_urdf_and_the_pretrained_policies(tmp_path):
    # build from a copy: a build/ folder left in the checkout by an earlier build would hide what is missing
    source = tmp_path / "src"
    ignore = shutil.ignore_patterns("__pycache__", "*.egg-info", "build")
    for name in (*SOURCES, "pyproject.toml", "setup.py", "README.md"):
        if not (ROOT / name).exists():
            continue
        copy = shutil.copytree if (ROOT / name).is_dir() else shutil.copy
        copy(ROOT / name, source / name, **({"ignore": ignore} if (ROOT / name).is_dir() else {}))
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "--no-build-isolation", "-w", str(tmp_path), "."],
        check=True, cwd=source,
    )  # fmt: skip
    (wheel,) = tmp_path.glob("monopick-*.whl")
    shipped = set(zipfile.ZipFile(wheel).namelist())
    wanted = {
        f"{target}/{path.relative_to(ROOT / source).as_posix()}"
        for source, target in SOURCES.items()
        for pattern in ("*.py", "*.urdf", "*.pt")
        for path in (ROOT / source).rglob(pattern)
        if "__pycache__" not in path.parts
    }
    assert any(name.startswith("monopick/diff/") for name in wanted)  # the folder #30 found missing
    missing = sorted(wanted - shipped)
    assert not missing, f"the wheel lacks {missing}"
