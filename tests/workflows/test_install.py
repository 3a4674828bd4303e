"""A regular `pip install .` (not editable) works from any folder: the configs ship inside the package.

The installed demo itself runs in test_demo.py (its shared fixture); these are the cheap checks around it.
"""

import shutil


def test_the_install_is_what_runs_and_it_resolves_the_shipped_configs(installed_jaxdc, tmp_path):
    code = "import jaxdc, jaxdc.config as c; print(jaxdc.__file__); print(c.resolve_config_path('synthetic'))"
    result = installed_jaxdc.python(code, cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    package, config = result.stdout.split()
    assert package == str(installed_jaxdc.site / "jaxdc" / "__init__.py")
    assert config == str(installed_jaxdc.site / "jaxdc" / "configs" / "synthetic.py")


def test_without_the_shipped_configs_the_demo_stops_with_a_config_error(installed_jaxdc, tmp_path):
    # Negative control: the same install less jaxdc/configs/ fails, so the check above is not vacuous.
    site = tmp_path / "site"
    shutil.copytree(installed_jaxdc.site, site, ignore=shutil.ignore_patterns("configs"))
    stripped = type(installed_jaxdc)(site)
    run = tmp_path / "run"
    run.mkdir()
    result = stripped.run("demo", "--smoke", cwd=run)
    assert result.returncode == 2
    assert "synthetic: config file not found" in result.stderr
