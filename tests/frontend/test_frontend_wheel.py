"""The dashboard ships inside the wheel: a wheel built from the repo holds every HTML/JS/CSS/SVG file of
frontend/, and once installed (not an editable checkout) the app finds them and serves the page."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
PACKAGES = ["core", "server", "storage", "bench", "frontend"]
ASSETS = {".html", ".js", ".css", ".svg"}

SERVE = r"""
import importlib.resources, json, sys
target, site, db = sys.argv[1:4]
sys.path[:0] = [target, site]  # run with -S: no .pth files, so the repo's editable install is out of the way
import frontend, server
from fastapi.testclient import TestClient
from server.api.app import create_app, frontend_dir
out = {"server": server.__file__, "frontend_dir": str(frontend_dir()),
       "resource": importlib.resources.files("frontend").joinpath("index.html").is_file(), "get": {}}
with TestClient(create_app(db)) as c:
    for path in ["/", "/js/main.js", "/js/state/url.js", "/css/app.css", "/img/icon.svg", "/static/plotly.min.js"]:
        r = c.get(path)
        out["get"][path] = [r.status_code, r.headers.get("content-type", ""), r.text if path == "/" else ""]
print(json.dumps(out))
"""


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    tmp = tmp_path_factory.mktemp("wheel")
    src = tmp / "src"
    src.mkdir()
    for f in ("pyproject.toml", "README.md"):
        shutil.copy2(REPO / f, src / f)
    for pkg in PACKAGES:
        if (REPO / pkg).is_dir():
            shutil.copytree(REPO / pkg, src / pkg, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    # --no-isolation: build with this environment's setuptools (no index to fetch a fresh one from);
    # --skip-dependency-check: setuptools >= 70.1 builds wheels itself, the separate `wheel` package is not needed
    r = subprocess.run([sys.executable, "-m", "build", "--wheel", "--no-isolation", "--skip-dependency-check",
                        "--outdir", str(tmp / "dist"), str(src)], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    wheels = list((tmp / "dist").glob("htlab-*.whl"))
    assert len(wheels) == 1, wheels
    return wheels[0]


def frontend_assets() -> set[str]:
    root = REPO / "frontend"
    return {f"frontend/{p.relative_to(root).as_posix()}" for p in root.rglob("*") if p.is_file() and p.suffix in ASSETS}


def test_wheel_holds_every_frontend_file(wheel):
    names = set(zipfile.ZipFile(wheel).namelist())
    assets = frontend_assets()
    assert {"frontend/index.html", "frontend/css/app.css", "frontend/js/main.js", "frontend/js/state/url.js"} <= assets
    assert not assets - names, f"missing from the wheel: {sorted(assets - names)}"
    assert "frontend/__init__.py" in names


def test_installed_wheel_serves_the_page(wheel, tmp_path):
    target = tmp_path / "site"
    r = subprocess.run([sys.executable, "-m", "pip", "install", "--quiet", "--no-deps", "--no-index", "--target",
                        str(target), str(wheel)], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    site = sysconfig.get_paths()["purelib"]
    r = subprocess.run([sys.executable, "-S", "-c", SERVE, str(target), site, str(tmp_path / "w.sqlite")],
                       capture_output=True, text=True, timeout=300, cwd=tmp_path,
                       env={"PATH": "/usr/bin:/bin", "HOME": str(tmp_path)})
    assert r.returncode == 0, r.stderr[-3000:]
    out = json.loads(r.stdout.strip().splitlines()[-1])
    assert out["server"].startswith(str(target)), out["server"]  # the installed copy, not the checkout
    assert Path(out["frontend_dir"]).is_relative_to(target)
    assert out["resource"]
    for path, (status, ctype, _) in out["get"].items():
        assert status == 200, (path, status)
        if path.endswith(".js"):
            assert "javascript" in ctype, (path, ctype)
    assert "<title>htlab" in out["get"]["/"][2] and 'src="js/main.js"' in out["get"]["/"][2]
