"""The wheel ships every package, the params and the JSBSim aircraft (a non-editable install from a
fresh clone once lacked companion.model: nothing in an editable checkout shows that)."""
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def _config():
    return tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]


def test_every_python_package_is_listed():
    listed = set(_config()["packages"])
    found = {".".join(p.parent.relative_to(ROOT).parts)
             for top in ("towcable", "companion", "sim") for p in (ROOT / top).rglob("__init__.py")}
    assert found, "no packages found"
    missing = sorted(found - listed)
    assert not missing, f"pyproject.toml [tool.setuptools] packages lacks {missing}"


def test_data_files_are_matched_by_package_data():
    cfg = _config()
    data = cfg["package-data"]
    params_root = ROOT / cfg["package-dir"]["towcable.params_data"]
    shipped = {f for pat in data["towcable.params_data"] for f in params_root.glob(pat)}
    wanted = {f for f in params_root.rglob("*") if f.suffix in (".toml", ".asc")}
    assert wanted and not sorted(wanted - shipped), sorted(wanted - shipped)
    sim_shipped = {f for pat in data["sim"] for f in (ROOT / "sim").glob(pat)}
    sim_wanted = set((ROOT / "sim" / "jsbsim").rglob("*.xml"))
    assert sim_wanted and not sorted(sim_wanted - sim_shipped), sorted(sim_wanted - sim_shipped)
