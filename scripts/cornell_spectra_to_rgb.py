#!/usr/bin/env python3
"""Convert the measured Cornell box spectra to the linear-sRGB values built into `radiosity`.

Method: reflectance spectra (400-700 nm, 4 nm) are integrated against the CIE 1931 2-degree
colour matching functions under an equal-energy illuminant, converted XYZ -> linear sRGB
(IEC 61966-2-1 matrix) and white-balanced (von Kries in RGB) so that a perfect reflector maps
to (1, 1, 1). The light's relative emission spectrum (4 samples, linearly interpolated) goes
through the same CMFs and matrix, without white balance, scaled so that its luminance Y is 12
W/(sr m^2) (the magnitude of the common `Ke 17 12 4` Cornell light).

Needs `colour-science` and `numpy` (PyPI). Prints Rust constants for crates/radiosity/src/scene/builtin.rs.
"""
import csv, sys, pathlib
import numpy as np
import colour

root = pathlib.Path(sys.argv[1] if len(sys.argv) > 1 else "../shared/scenes/cornell-box-measured")
rows = list(csv.DictReader(open(root / "reflectance.csv")))
wl = np.array([float(r["wavelength_nm"]) for r in rows])
cmfs = colour.MSDS_CMFS["CIE 1931 2 Degree Standard Observer"]
grid = np.arange(400, 701, 1.0)
xyz_bar = np.array([cmfs[w] for w in grid])
M = np.array([[3.2404542, -1.5371385, -0.4985314],
              [-0.9692660, 1.8760108, 0.0415560],
              [0.0556434, -0.2040259, 1.0572252]])

def to_rgb(spd):
    xyz = (spd[:, None] * xyz_bar).sum(0)
    return M @ xyz, xyz

white_rgb, _ = to_rgb(np.ones_like(grid))
for name in ("white", "green", "red"):
    refl = np.interp(grid, wl, [float(r[name]) for r in rows])
    rgb, _ = to_rgb(refl)
    rgb = rgb / white_rgb
    print(f"{name}: [{rgb[0]:.4f}, {rgb[1]:.4f}, {rgb[2]:.4f}]")
em = list(csv.DictReader(open(root / "light_emission.csv")))
ew = np.array([float(r["wavelength_nm"]) for r in em]); ev = np.array([float(r["relative_emission"]) for r in em])
spd = np.interp(grid, ew, ev)
rgb, xyz = to_rgb(spd)
rgb = rgb * 12.0 / xyz[1]
print(f"light Ke: [{rgb[0]:.4f}, {rgb[1]:.4f}, {rgb[2]:.4f}]")
