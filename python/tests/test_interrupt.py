"""Ctrl-C (KeyboardInterrupt) stops rendering between frames and leaves no thread behind; the
package installs no signal handler of its own."""

import json
import os

import pytest

from conftest import config_toml, run_python

THREADS = "len(os.listdir('/proc/self/task'))"


def test_keyboard_interrupt_stops_a_stream_and_its_threads(tmp_path):
    config = tmp_path / "config.toml"
    config.write_text(config_toml(sequences=8, frames=6))
    script = f"""
import json, os, signal, threading, time
import arsynth
def threads():
    return {THREADS}
def settle(target):
    deadline = time.time() + 20
    while threads() > target and time.time() < deadline:
        time.sleep(0.05)
    return threads()
handler = signal.getsignal(signal.SIGINT)
# The process's own worker pool starts with the first stream and stays.
list(arsynth.stream({str(config)!r}, frames=1))
time.sleep(1)
before = threads()
said = {{"before": before}}
# Ctrl-C in the loop's body, the stream closed by its with block.
seen, during = 0, 0
try:
    with arsynth.stream({str(config)!r}) as frames:
        total = len(frames)
        for frame in frames:
            seen += 1
            during = max(during, threads())
            signal.raise_signal(signal.SIGINT)
except KeyboardInterrupt:
    said["body"] = {{"seen": seen, "total": total, "during": during, "after": settle(before)}}
# Ctrl-C from elsewhere, without a with block: it lands in the stream's wait (which then
# stops the stream) or in the loop; the stream's threads end with it either way.
frames = arsynth.stream({str(config)!r})
threading.Timer(0.5, lambda: os.kill(os.getpid(), signal.SIGINT)).start()
try:
    for frame in frames:
        pass
    said["waiting"] = "no interrupt"
except KeyboardInterrupt:
    said["waiting"] = "interrupted"
del frames
if said["waiting"] == "interrupted":
    said["waiting"] = {{"after": settle(before)}}
said["handler_kept"] = signal.getsignal(signal.SIGINT) is handler
print(json.dumps(said))
"""
    r = run_python(script)
    assert r.returncode == 0, r.stderr
    said = json.loads(r.stdout.strip().splitlines()[-1])
    body = said["body"]
    assert body["seen"] == 1 and body["total"] == 48 and body["during"] > said["before"], said
    assert body["after"] == said["before"], f"threads left behind: {said}"
    assert said["waiting"] == {"after": said["before"]}, f"threads left behind: {said}"
    assert said["handler_kept"], said


def test_keyboard_interrupt_stops_generate_which_then_resumes(tmp_path):
    config = tmp_path / "config.toml"
    config.write_text(config_toml(sequences=4, frames=6))
    out = tmp_path / "out"
    script = f"""
import json, os, signal, threading, time
import arsynth
handler = signal.getsignal(signal.SIGINT)
# SIGINT once the first sequence's last frame is written: the run stops between frames.
def interrupt():
    last = {str(out / 'procedural-floor' / 'seq000' / '000005.labels.json')!r}
    while not os.path.exists(last):
        time.sleep(0.02)
    os.kill(os.getpid(), signal.SIGINT)
threading.Thread(target=interrupt, daemon=True).start()
try:
    arsynth.generate({str(config)!r}, out={str(out)!r})
    interrupted = False
except KeyboardInterrupt as e:
    interrupted = True
print(json.dumps({{"interrupted": interrupted, "manifest": os.path.exists({str(out / 'manifest.json')!r}),
    "handler_kept": signal.getsignal(signal.SIGINT) is handler}}))
"""
    r = run_python(script)
    assert r.returncode == 0, r.stderr
    said = json.loads(r.stdout.strip().splitlines()[-1])
    assert said["interrupted"] and not said["manifest"] and said["handler_kept"], (said, r.stderr)
    # The same call finishes what the interrupted one left.
    import arsynth

    arsynth.generate(config, out=out)
    assert len(arsynth.open(out)) == 24
