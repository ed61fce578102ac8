"""After ``make reports``: put back every regenerated figure that shows the same picture as the
committed one, so an unchanged tree stays unchanged (``git status`` clean) on any machine.

A PNG's bytes depend on the matplotlib and freetype builds and, through anti-aliasing, on the last
bits of the plotted numbers; the picture does not. Two versions are the same picture when they have
the same size and at most ``SAME_FRACTION`` of their pixels differ by more than ``LEVEL`` (of 255)
in any channel: rounding moves a line's edge by a fraction of a pixel, a changed result moves curves.
"""
import io
import subprocess
import sys
from pathlib import Path

import numpy as np
from PIL import Image

ROOT = Path(__file__).resolve().parents[1]
SAME_FRACTION = 1e-3
LEVEL = 64


def same_picture(a: bytes, b: bytes) -> bool:
    ia, ib = (np.asarray(Image.open(io.BytesIO(x)).convert("RGBA"), dtype=np.int16) for x in (a, b))
    if ia.shape != ib.shape:
        return False
    differ = np.any(np.abs(ia - ib) > LEVEL, axis=-1)
    return float(differ.mean()) <= SAME_FRACTION


def main() -> int:
    changed = subprocess.run(["git", "diff", "--name-only", "--", "reports/figures/*.png"], cwd=ROOT,
                             capture_output=True, text=True, check=True).stdout.split()
    kept = 0
    for name in changed:
        old = subprocess.run(["git", "show", f"HEAD:{name}"], cwd=ROOT, capture_output=True, check=True).stdout
        if same_picture(old, (ROOT / name).read_bytes()):
            (ROOT / name).write_bytes(old)
            kept += 1
    print(f"figures: {len(changed) - kept} changed, {kept} regenerated as the same picture (kept)", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
