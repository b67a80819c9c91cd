"""Screenshot of the web ostium picker for notebook 08 (which runs under nbval without a browser).

    python tools/web_picker_screenshot.py            # writes notebooks/images/web_picker.png

Serves `synva edit vessel.ply --web` for the P1 vessel of seed 0, opens it in headless Chromium
(the page object in `tests/web_page.py`), clicks the vessel pixel nearest the view centre, generates the
aneurysm and saves the page.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(ROOT / "notebooks" / "images" / "web_picker.png"))
    ap.add_argument("--seed", type=int, default=0, help="P1 vessel seed")
    args = ap.parse_args(argv)
    import sys

    sys.path.insert(0, str(ROOT / "tests"))
    from web_page import PickerPage, serve_in_subprocess

    from synva_lite import generate_vessel

    tmp = Path(tempfile.mkdtemp())
    ply = tmp / "vessel.ply"
    generate_vessel(seed=args.seed).mesh.export(ply)
    proc, url = serve_in_subprocess(ply, tmp / "edited")
    try:
        page = PickerPage(url)
        try:
            _, _, w, h = page.view_rect()
            # from the centre outwards until the click lands on the vessel
            offsets = [(0, 0)] + [(s * r, t * r) for r in range(12, int(min(w, h) / 2), 12)
                                  for s, t in ((1, 0), (-1, 0), (0, 1), (0, -1))]
            for dx, dy in offsets:
                if page.click_view(w / 2 + dx, h / 2 + dy)["point"] is not None:
                    break
            page.press("generate", until=lambda st: st["valid"] is not None)
            Path(args.out).parent.mkdir(parents=True, exist_ok=True)
            page.screenshot(args.out)
            print(f"wrote {args.out}: {page.text('status')}")
        finally:
            page.close()
    finally:
        proc.terminate()
        proc.wait(20)


if __name__ == "__main__":
    main()
