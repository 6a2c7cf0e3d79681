"""Regenerate src/clipgi/scene/data/hosek_wilkie_rgb.npz: the RGB tables of the Hosek-Wilkie sky (2012) and
sun (2013) models, read from the datasets that Mitsuba 3's wheel ships (mitsuba/data/sunsky/, 3-clause BSD,
Copyright (c) 2012-2013 Lukas Hosek and Alexander Wilkie; the licence is copied next to the npz).

    python tools/extract_hosek_wilkie.py

Arrays (float64, unchanged from the source):
  sky_params (10 turbidity, 2 albedo, 6 control points, 3 RGB, 9 coefficients A..I)
  sky_rad    (10 turbidity, 2 albedo, 6 control points, 3 RGB)           mean radiance per nm
  sun_rad    (10 turbidity, 45 elevation segments, 3 RGB, 4 powers of x, 6 powers of cos psi)
"""

from __future__ import annotations

import os
import re
import shutil

import numpy as np

OUT_DIR = os.path.join(os.path.dirname(__file__), "..", "src", "clipgi", "scene", "data")


def main() -> None:
    import mitsuba as mi

    mi.set_variant("scalar_rgb")
    src = os.path.join(os.path.dirname(mi.__file__), "data", "sunsky")
    path = os.path.join(src, "sunsky_datasets.bin")
    with open(path, "rb") as fh:
        raw = fh.read()
    # mi.TensorFile lists each field's dtype, byte offset and shape; its Python binding reads no data, so the
    # float64 fields are sliced out of the file at those offsets.
    listing = str(mi.TensorFile(path))
    fields = {m[0]: (m[1], int(m[2]), tuple(int(x) for x in m[3].split(",")))
              for m in re.findall(r'"(\w+)" => \[\s*dtype = (\w+),\s*offset = (\d+),\s*shape = \[([\d, ]+)\]', listing)}
    arrays = {}
    for name, field in (("sky_params", "sky_params_rgb"), ("sky_rad", "sky_rad_rgb"), ("sun_rad", "sun_rad_rgb")):
        dtype, offset, shape = fields[field]
        assert dtype == "float64", dtype
        n = int(np.prod(shape))
        arrays[name] = np.frombuffer(raw, "<f8", count=n, offset=offset).reshape(shape).copy()
    arrays["source"] = np.array(f"mitsuba {mi.__version__} data/sunsky/sunsky_datasets.bin")
    np.savez_compressed(os.path.join(OUT_DIR, "hosek_wilkie_rgb.npz"), **arrays)
    shutil.copyfile(os.path.join(src, "LICENSE"), os.path.join(OUT_DIR, "HOSEK_WILKIE_LICENSE.txt"))
    for k, v in arrays.items():
        print(k, v.shape)


if __name__ == "__main__":
    main()
