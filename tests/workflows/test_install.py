"""A regular `pip install .` (not editable) works from any folder: the configs and the pretrained model ship
inside the package.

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


def test_an_installed_jaxdc_records_no_git_commit_in_the_model_files_it_exports(installed_jaxdc, tmp_path):
    # The install lies outside any checkout of jaxdc; from the source tree (test_loop.py) it is the HEAD commit.
    result = installed_jaxdc.python("from jaxdc.train.model_file import git_commit; print(git_commit())", cwd=tmp_path)
    assert result.returncode == 0 and result.stdout.strip() == "None", result.stderr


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


def test_the_installed_wheel_completes_an_image_with_the_shipped_model(installed_jaxdc, tmp_path, user_image):
    rgb, sparse, K = user_image
    inputs = ("complete", "--rgb", rgb, "--sparse", sparse, "--K", K, "--out", "out")
    result = installed_jaxdc.run(*inputs, cwd=tmp_path)  # no --checkpoint
    assert result.returncode == 0, result.stderr[-2000:]
    shipped = installed_jaxdc.site / "jaxdc" / "pretrained" / "furnished.npz"  # the default
    assert f"using the shipped model {shipped}" in result.stderr
    assert (tmp_path / "out" / "depth.png").is_file() and "out/cloud.ply" in result.stdout.splitlines()
    # Negative control: an install without the model file stops with one line naming it.
    site = tmp_path / "site"
    shutil.copytree(installed_jaxdc.site, site, ignore=shutil.ignore_patterns("*.npz"))
    result = type(installed_jaxdc)(site).run(*inputs[:-1], "out2", cwd=tmp_path)
    assert result.returncode == 1 and not (tmp_path / "out2").exists()
    assert result.stderr.strip() == f"jaxdc complete: bad input: {site / 'jaxdc' / 'pretrained' / 'furnished.npz'}: " \
                                    "model file not found"
