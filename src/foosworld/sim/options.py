"""Command-line options that describe a simulated scene, shared by ``render`` and ``calibrate --sim``.

``add_scene_arguments(parser)`` adds them; ``scene_from_args(args)`` validates them once
and builds the :class:`SimTable`. Bad input raises ``ValueError`` / ``ProfileError``
with a message that says what to fix (the CLI prints it and exits 2).
"""

from __future__ import annotations

import argparse
import re

import numpy as np

from foosworld.camera import Camera
from foosworld.sim.poses import POSES, corners_in_view, default_intrinsics, pose_from_look_at, reference_pose
from foosworld.sim.profiles import BUILTIN_TABLES, TableProfile, load_profile
from foosworld.sim.scene import LIGHTS

_RES = re.compile(r"^\s*(\d+)\s*[xX×]\s*(\d+)\s*$")


def add_scene_arguments(parser: argparse.ArgumentParser) -> None:
    """Add ``--table --pose/--eye --look-at --up --focal-px --lambda --resolution --light --seed``."""
    g = parser.add_argument_group("simulated scene")
    g.add_argument(
        "--table",
        default="eutaft",
        help=f"built-in table ({', '.join(BUILTIN_TABLES)}) or a profile TOML file (default eutaft)",
    )
    g.add_argument(
        "--pose",
        type=int,
        choices=POSES,
        default=None,
        help="reference camera pose 1-4 (default 1 unless --eye is given)",
    )
    g.add_argument(
        "--eye",
        default=None,
        metavar="X,Y,Z",
        help="camera position in metres, table frame (above the table Z < 0)",
    )
    g.add_argument("--look-at", default=None, metavar="X,Y,Z", help="point the camera looks at, metres")
    g.add_argument(
        "--up", default="1,0,0", metavar="X,Y,Z", help="direction shown up in the image (default +X)"
    )
    g.add_argument("--focal-px", type=float, default=None, help="focal length in pixels (default 1152)")
    g.add_argument(
        "--lambda",
        dest="lam",
        type=float,
        default=None,
        help="division-model distortion in px^-2 (barrel < 0; default -153e-9)",
    )
    g.add_argument("--resolution", default="1080x1440", metavar="WxH", help="image size (default 1080x1440)")
    g.add_argument("--light", choices=LIGHTS, default="bright", help="lighting (default bright)")
    g.add_argument("--seed", type=int, default=0, help="seed for noise and encoders (default 0)")


def parse_resolution(text: str) -> tuple[int, int]:
    """``'1080x1440'`` → (1080, 1440)."""
    m = _RES.match(text)
    if not m:
        raise ValueError(f"--resolution {text!r}: write it as WIDTHxHEIGHT, e.g. 1080x1440")
    w, h = int(m.group(1)), int(m.group(2))
    if not (16 <= w <= 8192 and 16 <= h <= 8192):
        raise ValueError(f"--resolution {text!r}: width and height must lie in 16..8192 px")
    return w, h


def parse_vector(text: str, name: str) -> np.ndarray:
    """``'0.5,0.3,-1.2'`` → array (3,)."""
    try:
        v = np.array([float(x) for x in text.split(",")])
    except ValueError:
        raise ValueError(f"{name} {text!r}: give three numbers X,Y,Z in metres") from None
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise ValueError(f"{name} {text!r}: give three numbers X,Y,Z in metres")
    return v


def camera_from_args(args: argparse.Namespace, profile: TableProfile) -> Camera:
    """The camera the options describe; ``ValueError`` if it cannot see the whole table."""
    size = parse_resolution(args.resolution)
    if args.focal_px is not None and not args.focal_px > 0:
        raise ValueError(f"--focal-px must be positive, got {args.focal_px}")
    intr = default_intrinsics(args.focal_px, args.lam, size)
    if args.eye is not None or args.look_at is not None:
        if args.pose is not None:
            raise ValueError("give either --pose or --eye/--look-at, not both")
        if args.eye is None or args.look_at is None:
            raise ValueError("--eye and --look-at go together")
        cam = pose_from_look_at(
            parse_vector(args.eye, "--eye"),
            parse_vector(args.look_at, "--look-at"),
            parse_vector(args.up, "--up"),
            profile,
            intr,
        )
    else:
        cam = reference_pose(args.pose or 1, profile, intr)
    W, H = size
    edge = cam.undistort(np.array([[0.0, 0.0], [W - 1.0, H - 1.0]]))
    if not np.all(np.isfinite(edge)):
        raise ValueError(f"--lambda {intr.lam:g} folds a {W}x{H} image over itself; use a smaller |λ|")
    if not corners_in_view(cam, profile):
        raise ValueError(
            f"the camera does not see the whole table (pose {args.pose or 1}, f = {cam.focal_px:g} px, "
            f"{W}x{H}): a table corner falls outside the image; use a shorter --focal-px or another pose"
        )
    return cam


def scene_from_args(args: argparse.Namespace):  # type: ignore[no-untyped-def]
    """Build the :class:`foosworld.sim.table.SimTable` the options describe."""
    from foosworld.sim.table import SimTable

    profile = load_profile(args.table)
    cam = camera_from_args(args, profile)
    return SimTable(profile, cam, light=args.light, seed=args.seed)
