"""Command-line options that describe a simulated scene, shared by ``render`` and ``calibrate --sim``.

``add_scene_arguments(parser)`` adds them; ``scene_from_args(args)`` validates them once
and builds the :class:`SimTable`. Bad input raises ``ValueError`` / ``ProfileError``
with a message that says what to fix (the CLI prints it and exits 2).
"""

from __future__ import annotations

import argparse
import dataclasses
import re
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, TypeVar

import numpy as np

from foosworld.camera import Camera
from foosworld.sim.effects import CameraEffects
from foosworld.sim.lens import LENS_MODELS, Lens, LensCamera, make_camera, monotonic_over
from foosworld.sim.poses import POSES, corners_in_view, default_intrinsics, pose_from_look_at, reference_pose
from foosworld.sim.profiles import BUILTIN_TABLES, TableProfile, load_profile
from foosworld.sim.scene import LIGHTS, People

if TYPE_CHECKING:
    from _typeshed import DataclassInstance

    from foosworld.sim.table import SimTable

T = TypeVar("T", bound="DataclassInstance")


@dataclass(frozen=True)
class SimChoice:
    """Which simulated world an experiment runs in: a table (a built-in name or a profile
    TOML file), a reference camera pose (1-4) and the seed of everything random there."""

    table: str = "eutaft"
    pose: int = 2
    seed: int = 0


def settings_from_args(cls: type[T], args: argparse.Namespace, **overrides: Any) -> T:
    """``cls`` (a dataclass of settings) from the parsed options of the same names, then
    ``overrides`` for the fields whose option differs (a flag to negate, a string to parse)."""
    names = {f.name for f in dataclasses.fields(cls)}
    given = {k: v for k, v in vars(args).items() if k in names}
    return cls(**{**given, **overrides})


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
    w = parser.add_argument_group("simulated camera and room (beyond the method's assumptions)")
    w.add_argument(
        "--lens",
        choices=LENS_MODELS,
        default="division",
        help="lens model: the division model (--lambda), Brown-Conrady (--brown) or an equidistant "
        "fisheye (--fisheye-max-theta); default division",
    )
    w.add_argument(
        "--brown",
        default="-0.2,0.05,0,0,0",
        metavar="K1,K2,K3,P1,P2",
        help="Brown-Conrady coefficients on normalised coordinates (default -0.2,0.05,0,0,0)",
    )
    w.add_argument(
        "--fisheye-max-theta",
        type=float,
        default=75.0,
        metavar="DEG",
        help="widest ray a fisheye images, degrees off axis (default 75)",
    )
    w.add_argument(
        "--principal-point", default=None, metavar="U,V", help="principal point in px (default: image centre)"
    )
    w.add_argument("--noise", type=float, default=2.0, help="sensor noise, 8-bit grey levels (default 2)")
    w.add_argument("--exposure-s", type=float, default=0.0, help="exposure time for motion blur (default 0)")
    w.add_argument("--vignetting", type=float, default=0.0, help="light lost at the corners, 0-1 (default 0)")
    w.add_argument("--white-balance", default="1,1,1", metavar="R,G,B", help="channel gains (default 1,1,1)")
    w.add_argument("--jpeg-quality", type=int, default=None, help="JPEG-compress every frame at this quality")
    w.add_argument(
        "--people",
        choices=("none", "hands", "reach"),
        default="none",
        help="hands on the keeper, defence and opponent defence handles (hands), and an arm reaching "
        "over the table (reach); default none",
    )


def parse_resolution(text: str) -> tuple[int, int]:
    """``'1080x1440'`` → (1080, 1440)."""
    m = _RES.match(text)
    if not m:
        raise ValueError(f"--resolution {text!r}: write it as WIDTHxHEIGHT, e.g. 1080x1440")
    w, h = int(m.group(1)), int(m.group(2))
    if not (16 <= w <= 8192 and 16 <= h <= 8192):
        raise ValueError(f"--resolution {text!r}: width and height must lie in 16..8192 px")
    return w, h


def parse_vector(text: str, name: str, n: int = 3, what: str = "three numbers X,Y,Z in metres") -> np.ndarray:
    """``'0.5,0.3,-1.2'`` → array (n,)."""
    try:
        v = np.array([float(x) for x in text.split(",")])
    except ValueError:
        raise ValueError(f"{name} {text!r}: give {what}") from None
    if v.shape != (n,) or not np.all(np.isfinite(v)):
        raise ValueError(f"{name} {text!r}: give {what}")
    return v


def _intrinsics(args: argparse.Namespace, size: tuple[int, int]) -> Camera:
    """f, principal point and lens of the options (the division model: :func:`default_intrinsics`)."""
    pp = None
    if getattr(args, "principal_point", None) is not None:
        u, v = parse_vector(args.principal_point, "--principal-point", 2, "two numbers U,V in pixels")
        pp = (float(u), float(v))
    model = getattr(args, "lens", "division")
    if model == "division":
        return default_intrinsics(args.focal_px, args.lam, size, pp)
    if args.lam is not None:
        raise ValueError(f"--lambda is the division model's; with --lens {model} leave it out")
    if model == "brown":
        k1, k2, k3, p1, p2 = parse_vector(args.brown, "--brown", 5, "five numbers K1,K2,K3,P1,P2")
        lens = Lens("brown", k=(k1, k2, k3), p=(p1, p2))
    else:
        if not 10.0 < args.fisheye_max_theta < 89.0:
            raise ValueError(f"--fisheye-max-theta {args.fisheye_max_theta}: give 10-89 degrees")
        lens = Lens("fisheye", max_theta_deg=float(args.fisheye_max_theta))
    base = default_intrinsics(args.focal_px, None, size, pp)
    cam = make_camera(base.focal_px, base.principal_point_px, lens, size)
    W, H = size
    r_max = float(np.hypot(W, H)) / base.focal_px
    if model == "brown" and not monotonic_over(lens, 1.5 * r_max):
        raise ValueError(f"--brown {args.brown} folds the image over itself; use smaller coefficients")
    return cam


def scene_options(args: argparse.Namespace) -> dict[str, Any]:
    """SimTable keyword arguments of the options: light, seed, noise, camera effects, people."""
    wb = parse_vector(getattr(args, "white_balance", "1,1,1"), "--white-balance", 3, "three gains R,G,B")
    effects = CameraEffects(
        float(getattr(args, "exposure_s", 0.0)),
        float(getattr(args, "vignetting", 0.0)),
        (float(wb[0]), float(wb[1]), float(wb[2])),
        getattr(args, "jpeg_quality", None),
    )
    people = None
    kind = getattr(args, "people", "none")
    if kind != "none":
        people = People("#c68642", "#3a5f8f", held_rods=(0, 1, 6), reach=kind == "reach")
    noise = float(getattr(args, "noise", 2.0))
    if not noise >= 0:
        raise ValueError(f"--noise {noise}: give 0 or more grey levels")
    return {
        "light": args.light,
        "seed": args.seed,
        "noise_sigma": noise,
        "effects": effects,
        "people": people,
    }


def camera_from_args(args: argparse.Namespace, profile: TableProfile) -> Camera:
    """The camera the options describe; ``ValueError`` if it cannot see the whole table."""
    size = parse_resolution(args.resolution)
    if args.focal_px is not None and not args.focal_px > 0:
        raise ValueError(f"--focal-px must be positive, got {args.focal_px}")
    intr = _intrinsics(args, size)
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
    if not isinstance(cam, LensCamera) and not np.all(np.isfinite(edge)):  # a fisheye's corners may be dark
        raise ValueError(f"--lambda {intr.lam:g} folds a {W}x{H} image over itself; use a smaller |λ|")
    if not corners_in_view(cam, profile):
        raise ValueError(
            f"the camera does not see the whole table (pose {args.pose or 1}, f = {cam.focal_px:g} px, "
            f"{W}x{H}): a table corner falls outside the image; use a shorter --focal-px or another pose"
        )
    return cam


def scene_from_args(args: argparse.Namespace) -> SimTable:
    """Build the :class:`foosworld.sim.table.SimTable` the options describe."""
    from foosworld.sim.table import SimTable

    profile = load_profile(args.table)
    cam = camera_from_args(args, profile)
    return SimTable(profile, cam, **scene_options(args))
