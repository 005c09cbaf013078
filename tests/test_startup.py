"""Time to first solution: what importing the package and the command line load, and the
persistent cache of compiled programs (``polyseg_mol.cache``, ``polyseg cache``).

Times are not asserted (``comparisons/bench_startup.py`` measures them); what is
asserted is what gets imported, where the cache lives, and that a second
process loads its programs from the cache instead of compiling them.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from polyseg_mol import cache
from polyseg_mol.cli import main

HEAVY = ("scipy", "jax", "xarray", "pandas", "matplotlib", "sksundae", "netCDF4", "diffrax")


def _loaded_after(code: str, env=None) -> list[str]:
    probe = (f"import sys\n{code}\n"
             f"print(sorted({{m.split('.')[0] for m in sys.modules}} & {set(HEAVY)!r}))")
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True,
                         env={**os.environ, **(env or {})})
    return eval(out.stdout.strip().splitlines()[-1])


def test_import_loads_nothing_beyond_numpy():
    assert _loaded_after("import polyseg_mol") == []


@pytest.mark.parametrize("argv", [["--help"], ["scenes"], ["methods"]])
def test_the_listing_commands_load_nothing_heavy(argv):
    code = f"from polyseg_mol.cli import main\ntry:\n    main({argv!r})\nexcept SystemExit:\n    pass"
    assert _loaded_after(code) == []


def test_cache_location_follows_the_platform_and_the_environment(monkeypatch, tmp_path):
    import platformdirs

    monkeypatch.setattr(cache, "_configured", [])
    monkeypatch.delenv(cache.ENV, raising=False)
    if sys.platform.startswith("linux"):  # platformdirs' answer there: XDG_CACHE_HOME
        monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
        assert cache.directory() == str(tmp_path / "xdg" / "polyseg_mol" / "jax")
    asked = []
    monkeypatch.setattr(platformdirs, "user_cache_dir",
                        lambda *args, **kw: asked.append(args) or str(tmp_path / "Library" / "Caches" / args[0]))
    assert cache.directory() == str(tmp_path / "Library" / "Caches" / "polyseg_mol" / "jax")  # e.g. macOS
    assert asked == [("polyseg_mol",)]
    monkeypatch.setenv(cache.ENV, str(tmp_path / "mine"))
    assert cache.directory() == str(tmp_path / "mine")
    for off in ("off", "0", "False", "none", ""):
        monkeypatch.setenv(cache.ENV, off)
        assert cache.directory() is None and cache.info().directory is None
    with pytest.raises(ValueError, match="path: must be a directory name or None"):
        cache.configure(3)


def test_clear_removes_only_cache_entries(monkeypatch, tmp_path, capsys):
    monkeypatch.setattr(cache, "_configured", [])
    monkeypatch.setenv(cache.ENV, str(tmp_path))
    for name in ("jit_f-abc-cache", "jit_f-abc-atime", "jit_g-def-cache", "notes.txt"):
        (tmp_path / name).write_bytes(b"12345")
    kernels = tmp_path / "numba" / "0123abcd" / "polyseg_mol" / "model"  # numba mirrors the source's path
    kernels.mkdir(parents=True)
    for name in ("_numba_kernels.tendency-40.py311.nbi", "_numba_kernels.tendency-40.py311.1.nbc", "notes.txt"):
        (kernels / name).write_bytes(b"123")
    found = cache.info()
    assert (found.entries, found.size_bytes, found.kernels, found.kernel_bytes) == (2, 15, 1, 6)
    assert main(["cache", "info"]) == 0
    printed = capsys.readouterr().out
    assert f"cache            {tmp_path}\nentries          2\n" in printed
    assert f"numba kernels    1 (0.0 MiB) in {tmp_path / 'numba'}" in printed
    assert main(["cache", "clear"]) == 0
    assert "removed 3 compiled programs and kernels" in capsys.readouterr().out
    assert sorted(p.name for p in tmp_path.iterdir()) == ["notes.txt", "numba"]
    assert [p.name for p in kernels.iterdir()] == ["notes.txt"]


RUN_TWICE = """
import json, polyseg_mol as pm
scene = pm.Scene(name="startup", nz=6, ns=3, s_min=0.5, s_max=1.0, C=0.2, D=0.01, t_end=0.5)
r = pm.solve(scene, "tvd-jax")
print(json.dumps({k: r.stats[k] for k in ("cache_hits", "cache_misses")}))
"""


def test_a_second_process_loads_the_compiled_programs(tmp_path):
    env = {**os.environ, cache.ENV: str(tmp_path)}
    counts = []
    for _ in range(2):
        out = subprocess.run([sys.executable, "-c", RUN_TWICE], capture_output=True, text=True, check=True, env=env)
        counts.append(json.loads(out.stdout.strip().splitlines()[-1]))
    first, second = counts
    assert first["cache_misses"] >= 1 and first["cache_hits"] == 0
    assert second == {"cache_hits": first["cache_misses"], "cache_misses": 0}
    assert (tmp_path / cache.TAG_NAME).read_text().startswith("Signature: 8a477f597d28d172789f06886806bc55")


def test_an_unusable_cache_directory_is_refused_before_any_work(monkeypatch, tmp_path, capsys):
    monkeypatch.setattr(cache, "_configured", [])
    (tmp_path / "plain-file").write_text("")
    bad = tmp_path / "plain-file" / "programs"
    with pytest.raises(ValueError, match=rf"cache directory '{bad}' cannot be used: cannot create it \(Not a direc"):
        cache.configure(bad)
    assert cache._configured == []  # nothing changed
    with pytest.raises(ValueError, match="it exists and is not a directory"):
        cache.configure(tmp_path / "plain-file")
    out = tmp_path / "r.nc"
    assert main(["run", "paper-fig2", "--set", "grid.nz=8", "--set", "time.t_end=0.1", "--cache-dir", str(bad),
                 "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err == f"polyseg: error: --cache-dir: cache directory '{bad}' cannot be used: cannot create it " \
                  "(Not a directory)\n"
    assert not out.exists() and cache._configured == []


def test_an_unusable_cache_directory_from_the_environment_is_one_warning(monkeypatch, tmp_path):
    jax = pytest.importorskip("jax")
    (tmp_path / "plain-file").write_text("")
    bad = tmp_path / "plain-file" / "programs"
    monkeypatch.setattr(cache, "_configured", [])
    monkeypatch.setattr(cache, "_warned", set())
    monkeypatch.setenv(cache.ENV, str(bad))
    try:
        with pytest.warns(UserWarning) as caught:
            cache.apply()
            cache.apply()
        assert [str(w.message) for w in caught] == [
            f"cache directory '{bad}' (POLYSEG_CACHE_DIR) cannot be used: cannot create it (Not a directory); "
            "compiled programs are not cached (set POLYSEG_CACHE_DIR to a writable directory, or to 'off')"]
        assert jax.config.jax_enable_compilation_cache is False
    finally:
        monkeypatch.undo()
        cache.apply()  # JAX back on the session's cache
