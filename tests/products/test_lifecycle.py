"""The CLI's process allocates from one glibc malloc arena, so that section threads reuse each other's freed
memory (#18, peak memory per worker)."""
import os
import platform
import subprocess
import sys

import pytest

ARENAS = """
import ctypes, sys, threading
from crustflow.products.lifecycle import one_malloc_arena
chosen = one_malloc_arena() if sys.argv[1] == "one" else False
together = threading.Barrier(4)
def work():                      # every thread allocates before any ends (an ended thread's arena is reused)
    kept = [bytearray(200) for _ in range(20000)]
    together.wait()
threads = [threading.Thread(target=work) for _ in range(4)]
for t in threads: t.start()
for t in threads: t.join()
libc = ctypes.CDLL("libc.so.6")
libc.fopen.restype = ctypes.c_void_p
stream = libc.fopen(sys.argv[2].encode(), b"w")
libc.malloc_info(0, ctypes.c_void_p(stream))
libc.fclose(ctypes.c_void_p(stream))
print(chosen, open(sys.argv[2]).read().count("<heap nr="))
"""


def _arenas(tmp_path, how: str, arena_max: str | None = None) -> tuple[str, int]:
    env = {k: v for k, v in os.environ.items() if k != "MALLOC_ARENA_MAX"}
    env.update({"MALLOC_ARENA_MAX": arena_max} if arena_max else {})
    out = subprocess.run([sys.executable, "-c", ARENAS, how, str(tmp_path / f"{how}.xml")], capture_output=True,
                         text=True, check=True, env=env).stdout.split()
    return out[0], int(out[1])


@pytest.mark.skipif(platform.libc_ver()[0] != "glibc", reason="glibc's malloc arenas")
def test_threads_share_one_malloc_arena_unless_the_environment_says_otherwise(tmp_path):
    assert _arenas(tmp_path, "default")[1] == 5                    # glibc's own choice: an arena per thread
    assert _arenas(tmp_path, "one") == ("True", 1)
    chosen, arenas = _arenas(tmp_path, "one", "3")
    assert chosen == "False" and arenas == 3                       # an explicit setting is left as it is
