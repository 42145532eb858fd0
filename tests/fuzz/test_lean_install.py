"""The flight app imports and checks its config without the optional extras (plots, eval)."""

from __future__ import annotations

import subprocess
import sys
import textwrap
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
BLOCKED = ("matplotlib", "tqdm", "dask", "distributed")

# A meta-path finder that refuses the optional packages, as on a flight computer that never installed them.
_BLOCKER = textwrap.dedent(
    f"""
    import sys
    BLOCKED = {BLOCKED!r}

    class Block:
        def find_spec(self, name, path=None, target=None):
            if name.split(".")[0] in BLOCKED:
                raise ModuleNotFoundError(f"No module named {{name!r}} (blocked by the test)", name=name)
            return None

    sys.meta_path.insert(0, Block())
    """
)


def _run(body: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-c", _BLOCKER + textwrap.dedent(body)], cwd=ROOT,
                          capture_output=True, text=True, timeout=120, check=False)


def test_flight_modules_import_without_plots_and_eval_extras() -> None:
    proc = _run(
        """
        import importlib, pkgutil, sys
        import squeeze_onboard
        skipped = ("squeeze_onboard.evaluation", "squeeze_onboard.demo.plots")
        names = [m.name for m in pkgutil.walk_packages(squeeze_onboard.__path__, "squeeze_onboard.")
                 if not m.name.startswith(skipped)]
        for name in names:
            importlib.import_module(name)
        from squeeze_onboard import cli
        assert cli.main(["check-config", "config/squeeze.yaml"]) == 0
        leaked = [m for m in sys.modules if m.split(".")[0] in BLOCKED]
        assert not leaked, leaked
        print(len(names), "modules")
        """
    )
    assert proc.returncode == 0, proc.stderr
    assert int(proc.stdout.split()[-2]) > 40  # walked the whole package, not an empty list


def test_the_blocker_really_blocks() -> None:
    proc = _run("import matplotlib")
    assert proc.returncode != 0 and "blocked by the test" in proc.stderr


def test_plot_and_evaluate_name_the_extra_to_install(tmp_path: Path) -> None:
    log = tmp_path / "flight.csv"
    log.write_text("time_s\n0\n")
    proc = _run(
        f"""
        from squeeze_onboard import cli
        assert cli.main(["plot", {str(log)!r}]) == 1
        assert cli.main(["evaluate", "--help"]) == 1
        """
    )
    assert proc.returncode == 0, proc.stderr
    assert "pip install 'squeeze-onboard[plots]'" in proc.stderr
    assert "pip install 'squeeze-onboard[eval]'" in proc.stderr


def test_the_install_leaves_the_extras_out_and_test_pulls_them_in() -> None:
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    core = " ".join(project["dependencies"])
    assert not any(name in core for name in BLOCKED)
    extras = project["optional-dependencies"]
    assert any(d.startswith("matplotlib") for d in extras["plots"])
    assert {"tqdm", "dask[distributed]"} <= {d.split(">")[0] for d in extras["eval"]}
    test = {d.split(">")[0] for d in extras["test"]}
    assert {"matplotlib", "tqdm", "dask[distributed]", "pytest", "hypothesis"} <= test
    install = (ROOT / "tools" / "install-service").read_text()
    assert '/venv/bin/pip" install --quiet "$PREFIX/src"' in install  # no extras on the vehicle
