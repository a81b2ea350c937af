"""The core is the algorithm: importing any of its modules loads no simulator, plotting,
benchmark peer, progress bar or cluster library (each checked in a fresh interpreter)."""

import pkgutil
import subprocess
import sys
from pathlib import Path

import fml_drake

HEAVY = ("pydrake", "matplotlib", "movement_primitives", "gmr", "tqdm", "dask", "distributed")

# every module of the core package (new modules are checked without listing them here);
# not __main__, which runs the command line when imported
CORE = sorted(
    f"fml_drake.{info.name}" for info in pkgutil.iter_modules([str(Path(fml_drake.__file__).parent)])
    if not info.ispkg and info.name != "__main__"
)


def _loaded_after_import(statement: str) -> list[str]:
    probe = (
        f"import sys\n{statement}\n"
        f"print(' '.join(sorted({{m.split('.')[0] for m in sys.modules}} & set({HEAVY!r}))), end=' ')"
    )
    result = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    return result.stdout.split()


def test_the_core_is_every_module_but_the_benchmark_package():
    names = set(CORE)
    assert {"fml_drake.grid", "fml_drake.waves", "fml_drake.fm2", "fml_drake.learning", "fml_drake.paths",
            "fml_drake.anisotropic", "fml_drake.obstacles", "fml_drake.metrics", "fml_drake.config",
            "fml_drake.orientation"} <= names  # fmt: skip
    assert not any(name.startswith("fml_drake.bench") for name in names)


def test_importing_the_core_modules_loads_no_heavy_library():
    # one fresh interpreter imports them one by one and names the module after which a
    # heavy library first appears (one interpreter per module costs minutes on 2 cores)
    statement = (
        f"import importlib\nfound = []\nfor name in {CORE!r}:\n"
        f"    importlib.import_module(name)\n"
        f"    found += [f'{{name}}->{{m}}' for m in {HEAVY!r} if m in sys.modules and not any(m in f for f in found)]\n"
        f"print(' '.join(found))"
    )
    assert _loaded_after_import(statement) == []


def test_the_public_names_load_no_heavy_library():
    statement = "import fml_drake\nfor name in fml_drake.__all__: getattr(fml_drake, name)"
    assert _loaded_after_import(statement) == []


def test_the_benchmark_data_and_reports_load_no_simulator_and_no_peer():
    loaded = _loaded_after_import("import fml_drake.bench.data, fml_drake.bench.report, fml_drake.bench.cli")
    assert not set(loaded) & {"pydrake", "movement_primitives", "gmr", "dask", "distributed", "matplotlib"}
