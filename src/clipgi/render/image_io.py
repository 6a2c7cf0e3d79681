"""Writing and reading images: PNG (tone-mapped sRGB, 8 bit) and OpenEXR (linear float32)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .tonemap import tonemap

SUPPORTED = (".png", ".exr")


def _suffix(path) -> str:
    s = Path(path).suffix.lower()
    if s not in SUPPORTED:
        raise ValueError(f"unsupported image extension {s!r} for {str(path)!r}; supported: {', '.join(SUPPORTED)}")
    return s


def write_image(path, radiance: np.ndarray, exposure: float | None = None, mask: np.ndarray | None = None) -> Path:
    """Write linear radiance (H, W, 3). ``.png``: tone-mapped sRGB (see :func:`tonemap`; exposure in stops,
    None = auto); ``.exr``: linear float32, unchanged (exposure ignored). Returns the path."""
    path = Path(path)
    s = _suffix(path)
    r = np.asarray(radiance)
    if r.ndim != 3 or r.shape[2] != 3:
        raise ValueError(f"write_image: radiance must be (H, W, 3), got {r.shape}")
    if s == ".png":
        from PIL import Image

        Image.fromarray(tonemap(r, exposure, mask), "RGB").save(path)
    else:
        import OpenEXR

        header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
        with OpenEXR.File(header, {"RGB": np.ascontiguousarray(r, np.float32)}) as f:
            f.write(str(path))
    return path


def read_image(path) -> np.ndarray:
    """``.exr`` -> (H, W, 3) float32 linear; ``.png`` -> (H, W, 3) uint8 sRGB."""
    path = Path(path)
    s = _suffix(path)
    if not path.exists():
        raise FileNotFoundError(f"no image at {str(path)!r}")
    if s == ".png":
        from PIL import Image

        with Image.open(path) as im:
            return np.asarray(im.convert("RGB"))
    import OpenEXR

    with OpenEXR.File(str(path)) as f:
        ch = f.channels()
        if "RGB" in ch:
            return np.asarray(ch["RGB"].pixels, np.float32)[..., :3]
        if all(c in ch for c in "RGB"):
            return np.stack([np.asarray(ch[c].pixels, np.float32) for c in "RGB"], axis=-1)
        raise ValueError(f"{str(path)!r}: EXR has no R, G, B channels (has {sorted(ch)})")
