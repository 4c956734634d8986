"""Writes l-panel.npy: the L-shaped panel of Winkler, Hofstetter and Niederwanger (2001), a
classic test of concrete fracture, as one value per module (1: concrete) for ldem's
geometry.shape = "voxels".

The panel lies in the x-z plane: a 500 mm square with its lower right 250 mm square removed,
100 mm thick (y). With 12.5 mm modules that is 40 x 8 x 40 modules; arrays are indexed
[x, y, z] (numpy's C order, as ldem reads them).

    python3 l_panel.py [MODULES_ACROSS]   (default 40)
"""
import sys

import numpy as np

n = int(sys.argv[1]) if len(sys.argv) > 1 else 40  # modules across the 500 mm square
t = max(1, round(n * 100 / 500))  # modules through the 100 mm thickness
mask = np.ones((n, t, n), dtype=np.uint8)
x = (np.arange(n) + 0.5) / n  # module centres over the square's side, 0..1
z = (np.arange(n) + 0.5) / n
lower_right = (x[:, None] > 0.5) & (z[None, :] < 0.5)
mask[lower_right[:, None, :].repeat(t, axis=1)] = 0
np.save("l-panel.npy", mask)
print(f"l-panel.npy: {mask.shape} modules, {int(mask.sum())} of concrete")
