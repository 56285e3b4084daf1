"""`arsynth.stream` writes no file: it runs with a read-only working folder, TMPDIR and
HOME (so no mesh cache either), and those folders stay empty."""

import json
import os
import shutil
import stat
import tempfile

from conftest import config_toml, run_python


def test_stream_writes_nothing(cli_dataset):
    config, dataset = cli_dataset
    base = tempfile.mkdtemp(prefix="arsynth-readonly-")
    try:
        os.chmod(base, 0o755)
        folders = {name: os.path.join(base, name) for name in ("cwd", "tmp", "home")}
        readable_config = os.path.join(base, "config.toml")
        shutil.copy(config, readable_config)
        os.chmod(readable_config, 0o644)
        for folder in folders.values():
            os.mkdir(folder)
            os.chmod(folder, stat.S_IRUSR | stat.S_IXUSR | stat.S_IRGRP | stat.S_IXGRP | stat.S_IROTH | stat.S_IXOTH)
        script = f"""
import json, os, tempfile
import arsynth
probe = os.path.join(os.getcwd(), "probe")
try:
    open(probe, "w").close()
    writable = True
except OSError:
    writable = False
labels = [f["labels"] for f in arsynth.stream({readable_config!r}, frames=4)]
print(json.dumps({{"writable": writable, "tmpdir": tempfile.gettempdir(), "labels": labels}}))
"""
        env = {"TMPDIR": folders["tmp"], "HOME": folders["home"], "XDG_CACHE_HOME": os.path.join(folders["home"], ".cache")}
        run_env = {k: v for k, v in os.environ.items() if k != "ARSYNTH_CACHE_DIR"}
        run_env.update(env)
        r = run_python(script, env=run_env, cwd=folders["cwd"], obey_permissions=True)
        assert r.returncode == 0, r.stderr
        said = json.loads(r.stdout.strip().splitlines()[-1])
        assert not said["writable"], "the working folder was writable: the test proves nothing"
        for name, folder in folders.items():
            assert os.listdir(folder) == [], f"{name} ({folder}) has {os.listdir(folder)}"
        from conftest import frame_files

        want = [json.loads(p.read_text()) for p in list(frame_files(dataset))[:4]]
        assert said["labels"] == want
    finally:
        for root, dirs, _ in os.walk(base):
            for d in dirs:
                os.chmod(os.path.join(root, d), 0o755)
        shutil.rmtree(base, ignore_errors=True)


def test_stream_reads_the_mesh_cache_and_leaves_it_unchanged(tmp_path):
    config = tmp_path / "config.toml"
    config.write_text(config_toml(sequences=1, frames=2))
    cache = tmp_path / "cache"
    from conftest import cli

    cli("generate", "--quiet", "--config", config, "--out", tmp_path / "out", env={**os.environ, "ARSYNTH_CACHE_DIR": str(cache)})

    def snapshot():
        return sorted((str(p.relative_to(cache)), p.stat().st_size, p.stat().st_mtime_ns) for p in cache.rglob("*"))

    before = snapshot()
    assert len(before) > 2, "generate filled the cache"
    script = f"""
import arsynth
print(len([f for f in arsynth.stream({str(config)!r})]))
"""
    r = run_python(script, env={"ARSYNTH_CACHE_DIR": str(cache)})
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip().splitlines()[-1] == "2"
    assert snapshot() == before
