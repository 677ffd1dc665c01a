import pytest

from dem import params as P


@pytest.fixture
def start_params():
    """Table 4 starting values for all levels (a complete, valid parameter document)."""
    return P.starting_params()


@pytest.fixture(scope="session")
def goldens_script():
    """bench/dem_goldens.py as a module: the script that writes the DEM goldens and measures them."""
    import importlib.util
    from pathlib import Path
    path = Path(__file__).resolve().parents[2] / "bench" / "dem_goldens.py"
    spec = importlib.util.spec_from_file_location("dem_goldens", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="session")
def golden_matrix_bend(goldens_script):
    """The matrix-bar golden's run (coarse, packing 0, shipped parameters, the code's bend protocol), made
    once for the golden check and the loading-rate check."""
    return goldens_script.run_golden("matrix_bend")
