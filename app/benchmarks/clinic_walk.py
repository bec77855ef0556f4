"""The clinic walk's screenshots kept for the notes (docs/walk/): `python -m app.benchmarks.clinic_walk`.

Runs tests/test_clinic_walk.py (the clinic's second pass in Chromium at 1366 x 900 and 390 x 844) with
BALANCE_WALK_SHOTS naming a temporary folder, so that the walk's own assertions hold for every screenshot kept;
then keeps the steps KEPT names, each the full page reduced to a palette of a few colours (and scaled down only
where that is not enough) so that it stays under MAX_BYTES, as PNG in the output folder. `--shots DIR` reuses the
screenshots of an earlier walk instead of walking again. docs/walk/README.md says what each one shows.
"""

from __future__ import annotations

import argparse
import io
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
WALK_TEST = "tests/test_clinic_walk.py"
MAX_BYTES = 250_000
KEPT: tuple[tuple[int, str], ...] = (
    (1366, "subject-form-mistakes"),
    (390, "subject-form-mistakes"),
    (390, "label-in-use"),
    (1366, "region-form-coarse"),
    (390, "region-form-coarse"),
    (1366, "visits-corrected-withdrawn"),
    (390, "visits-corrected-withdrawn"),
    (1366, "record-history"),
    (1366, "compare"),
    (1366, "report"),
    (390, "report"),
    (1366, "subjects"),
)
"""(window width in px, the walk's step name) of each screenshot kept, in the order of docs/walk/README.md."""


def walk(shots: Path) -> None:
    """Run the walk test, its screenshots written to `shots`; CalledProcessError when it fails."""
    env = {**os.environ, "BALANCE_WALK_SHOTS": str(shots)}
    command = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-rs", WALK_TEST]
    subprocess.run(command, cwd=ROOT, env=env, check=True)


def step_shot(shots: Path, width: int, step: str) -> Path:
    """The walk's screenshot of `step` at `width` ({width}px-{number}-{step}.png)."""
    found = sorted(shots.glob(f"{width}px-*-{step}.png"))
    if len(found) != 1:
        raise FileNotFoundError(f"expected one screenshot of step {step!r} at {width} px in {shots}, found {found}")
    return found[0]


def compact_png(path: Path, max_bytes: int = MAX_BYTES) -> bytes:
    """The screenshot as a palette PNG under max_bytes: 256 colours, else 128, 64 or 32, at full size and then at
    0.8, 0.64 and 0.5 of it (text stays sharp at full size, where a photograph's JPEG would blur it)."""
    from PIL import Image

    image = Image.open(path).convert("RGB")
    for scale in (1.0, 0.8, 0.64, 0.5):
        size = (round(image.width * scale), round(image.height * scale))
        scaled = image if scale == 1.0 else image.resize(size, Image.Resampling.LANCZOS)
        for colours in (256, 128, 64, 32):
            palette = scaled.quantize(colors=colours, method=Image.Quantize.FASTOCTREE, dither=Image.Dither.NONE)
            out = io.BytesIO()
            palette.save(out, "PNG", optimize=True)
            if out.tell() <= max_bytes:
                return out.getvalue()
    raise ValueError(f"{path.name} stays above {max_bytes} bytes at half size and 32 colours: crop it")


def keep(shots: Path, out_dir: Path) -> list[Path]:
    """Write the KEPT screenshots of `shots` to out_dir as {nn}-{width}px-{step}.png; their paths."""
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    for number, (width, step) in enumerate(KEPT, start=1):
        target = out_dir / f"{number:02d}-{width}px-{step}.png"
        target.write_bytes(compact_png(step_shot(shots, width, step)))
        written.append(target)
    return written


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "walk", help="where to keep them")
    parser.add_argument("--shots", type=Path, help="the screenshots of an earlier walk (default: walk now)")
    args = parser.parse_args(argv)
    shots = args.shots
    if shots is None:
        shots = Path(tempfile.mkdtemp(prefix="clinic-walk-"))
        walk(shots)
    if not any(shots.glob("*.png")):
        raise SystemExit(f"no screenshots in {shots}: was the walk skipped (it needs Chromium)?")
    for path in keep(shots, args.out):
        print(f"{path.relative_to(ROOT) if path.is_relative_to(ROOT) else path}: {path.stat().st_size // 1024} KB")


if __name__ == "__main__":
    main()
