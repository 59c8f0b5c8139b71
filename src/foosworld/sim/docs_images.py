"""Regenerate ``docs/images/pose-1.png`` … ``pose-4.png``: EUTAFT at the four reference poses.

Run: ``python -m foosworld.sim.docs_images [--out docs/images] [--size 360x480]``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import cv2

from foosworld.sim.poses import POSES, reference_pose
from foosworld.sim.profiles import load_profile
from foosworld.sim.table import SimTable


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", type=Path, default=Path("docs/images"))
    ap.add_argument("--size", default="360x480")
    ap.add_argument("--light", default="bright")
    args = ap.parse_args(argv)
    w, h = (int(v) for v in args.size.lower().split("x"))
    profile = load_profile("eutaft")
    args.out.mkdir(parents=True, exist_ok=True)
    for pose in POSES:
        table = SimTable(profile, reference_pose(pose, profile), light=args.light, seed=pose)
        table.set_alphas({"keeper": 0.5, "defence": 0.3, "midfield": 0.6, "attack": 0.4})
        table.set_alphas({"keeper": 0.5, "defence": 0.6, "midfield": 0.4, "attack": 0.7}, team="opponent")
        table.set_angles({"attack": 0.5, "midfield": -0.3})
        table.place_ball((0.55 * profile.ratios.d_l, 0.43))
        img = cv2.resize(table.frames.grab().image, (w, h), interpolation=cv2.INTER_AREA)
        cv2.imwrite(str(args.out / f"pose-{pose}.png"), img)
        table.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
