"""The wheel: built-in behaviours ship as data, nothing named ``tasks`` is importable from it."""

import os
import site
import subprocess
import sys
import zipfile

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def test_wheel_ships_behaviours_and_no_top_level_tasks_package(tmp_path):
    subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps",
                    "-w", str(tmp_path), ROOT], check=True, capture_output=True)
    (wheel,) = [p for p in os.listdir(tmp_path) if p.endswith(".whl")]
    names = zipfile.ZipFile(tmp_path / wheel).namelist()
    tops = {n.split("/")[0] for n in names}
    assert "tasks" not in tops, tops
    shipped = {os.path.basename(n) for n in names if "/share/wbc/tasks/" in n}
    assert {"stand.py", "walk.py", "jump.py", "climb_ladder.py", "wipe_window.py"} <= shipped
    # install it into a fresh venv that borrows this environment's dependencies, and discover
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True)
    py = venv / "bin" / "python"
    sp = subprocess.run([str(py), "-c", "import site; print(site.getsitepackages()[0])"],
                        check=True, capture_output=True, text=True).stdout.strip()
    deps = [p for p in site.getsitepackages() if os.path.isdir(p)]
    with open(os.path.join(sp, "_deps.pth"), "w") as fh:  # addsitedir also reads their .pth files
        fh.write("".join(f"import site; site.addsitedir({p!r})\n" for p in deps))
    subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--ignore-installed",
                    "--prefix", str(venv),
                    str(tmp_path / wheel)], check=True, capture_output=True)
    code = ("import wbc, os; from wbc.behaviour import discover; "
            "assert 'site-packages' in wbc.__file__, wbc.__file__; print(sorted(discover()))")
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}  # the installed wheel, not a checkout
    out = subprocess.run([str(py), "-c", code], cwd=str(tmp_path), check=True, capture_output=True, text=True,
                         env=env)
    for name in ("stand", "walk", "jump", "climb_ladder", "wipe_window"):
        assert name in out.stdout, out.stdout
