"""A record's peak memory is its own process's, not what Linux carries over from the parent that started it."""
import subprocess
import sys

import numpy as np

from crustflow.pipeline import peak_rss_mib


def test_the_peak_is_the_process_own_not_its_parent_s():
    held = np.ones(600 << 17)               # 600 MiB, touched: in this process's resident set
    assert peak_rss_mib() >= 600
    code = "from crustflow.pipeline import peak_rss_mib; print(peak_rss_mib())"
    child = float(subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True).stdout)
    assert 10 < child < 300, child          # ru_maxrss would say >= 600 here
    del held
