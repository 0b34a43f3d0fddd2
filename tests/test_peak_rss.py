"""A record's peak memory is its own process's, not what Linux carries over from the parent that started it."""
import subprocess
import sys

# a parent holding 600 MiB (touched) starts a child that reports peak_rss_mib; run in a process of its own so that
# this test's 600 MiB stays out of the test session
PARENT = """
import subprocess, sys
import numpy as np
held = np.ones(600 << 17)
code = "from crustflow.pipeline import peak_rss_mib; print(peak_rss_mib())"
print(subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True).stdout.strip())
from crustflow.pipeline import peak_rss_mib
print(peak_rss_mib())
"""


def test_the_peak_is_the_process_own_not_its_parent_s():
    out = subprocess.run([sys.executable, "-c", PARENT], check=True, capture_output=True, text=True).stdout.split()
    child, parent = float(out[0]), float(out[1])
    assert parent >= 600
    assert 10 < child < 300, child          # ru_maxrss would say >= 600 here
