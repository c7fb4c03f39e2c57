"""A second start of a vcc command loads every kernel from numba's cache instead of compiling it again."""
import os
import subprocess
import sys


def _start(cache_dir):
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache_dir), NUMBA_DEBUG_CACHE="1")
    code = "import vcc.tools.bench as b; b.warm_compile()"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=600)
    assert out.returncode == 0, out.stderr[-2000:]
    text = out.stdout + out.stderr
    return text.count("[cache] data saved"), text.count("[cache] data loaded")


def test_second_start_does_not_recompile(tmp_path):
    saved_first, _ = _start(tmp_path)
    saved_again, loaded_again = _start(tmp_path)
    assert saved_first > 5          # the first start compiled and stored the kernels
    assert saved_again == 0         # the second compiled nothing
    assert loaded_again >= saved_first - 2   # inlined helpers may be stored but never loaded on their own
