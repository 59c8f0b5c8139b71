"""Both teams' colours from a video, and which team is ours (METHOD §5, invariants 1, 2, 8).

During play every rod moves, so motion identifies a team as in encoder calibration
(:func:`~foosworld.vision.motion.identify_team_by_motion`): the colour that moves as 11
blobs. With that colour blanked out of the frames, the same search finds the other team.
A colour is kept only if, in most sampled frames, its blobs hold the 1-2-3-5-5-3-2-1
layout by the projective invariants (:func:`~foosworld.vision.foosmen.identify_foosmen`),
so a moving hand or a shirt never becomes a team.

Which team is ours: the identification orders each team's rods from its keeper towards
its attack (``x_direction_px``), so the team that defends the goal on a given side of
the image is the one whose +X points away from that side.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from foosworld.errors import CalibrationError
from foosworld.topology import DEFAULT_LAYOUT, Layout, TableLayoutError
from foosworld.vision.blobs import detect_colour_blobs
from foosworld.vision.colour import ColourModel, circular_mean_hue
from foosworld.vision.foosmen import FoosmenIdentification, identify_foosmen
from foosworld.vision.motion import identify_team_by_motion, median_background, moving_mask
from foosworld.vision.scenery import blank, static_colour_mask

SIDES: dict[str, tuple[float, float]] = {
    "left": (1.0, 0.0),
    "right": (-1.0, 0.0),
    "top": (0.0, 1.0),
    "bottom": (0.0, -1.0),
}
"""Image side of the defended goal → image direction of that team's attack (+X)."""


@dataclass(frozen=True)
class Team:
    """One team found in the video.

    ``colour``: its HSV model; ``hex``: its median colour in the frames, '#rrggbb';
    ``static_mask``: (H, W) bool, scenery of its colour that never moved (blanked before
    looking for its foosmen); ``x_direction_px``: (2,) unit image direction of its attack;
    ``identified``: sampled frames where the invariants found its 11 foosmen, of ``sampled``.
    """

    colour: ColourModel
    hex: str
    static_mask: np.ndarray
    x_direction_px: np.ndarray
    identified: int
    sampled: int
    source: str  # "given" or "motion"


@dataclass(frozen=True)
class Teams:
    controlled: Team
    opponent: Team | None
    controlled_side: str
    notes: tuple[str, ...]


def median_hex(colour: ColourModel, images: Sequence[np.ndarray]) -> str:
    """'#rrggbb' of the median BGR of the pixels of ``colour`` in ``images``."""
    px = [img[colour.mask(img) > 0] for img in images]
    allpx = np.concatenate(px) if px else np.zeros((0, 3), np.uint8)
    if len(allpx) == 0:
        return "#000000"
    b, g, r = (int(v) for v in np.median(allpx, axis=0))
    return f"#{r:02x}{g:02x}{b:02x}"


def _identify_in(
    colour: ColourModel, images: Sequence[np.ndarray], static: np.ndarray, layout: Layout
) -> list[FoosmenIdentification]:
    out = []
    for img in images:
        blobs = detect_colour_blobs(blank(img, static), colour)
        try:
            out.append(identify_foosmen(blobs.uv_px, layout=layout))
        except TableLayoutError:
            continue
    return out


def sharpen_colour(colour: ColourModel, images: Sequence[np.ndarray], max_px: int = 6000) -> ColourModel:
    """Narrow a team colour so it keeps what moves and drops team-coloured scenery.

    A model learned from motion (or given as hex) may reach the hue of still scenery (a
    brown wooden wall next to a red team); a foosman touching that wall then merges with
    it. The pixels of the colour that moved (against the median background) are the
    team; those of the colour in nearly every frame are scenery. Over a small grid of
    narrower hue, saturation and value bounds, keep the one that best separates them
    (kept share of moving pixels minus kept share of static ones).
    """
    hsv = [cv2.cvtColor(im, cv2.COLOR_BGR2HSV) for im in images]
    static = static_colour_mask(colour, images)
    if not static.any():
        return colour
    bg = median_background(list(images))
    rng = np.random.default_rng(0)

    def pick(px: np.ndarray) -> np.ndarray:
        return px if len(px) <= max_px else px[rng.choice(len(px), max_px, replace=False)]

    mov = pick(
        np.concatenate(
            [
                h[(colour.mask_hsv(h) > 0) & (moving_mask(im, bg) > 0) & ~static]
                for h, im in zip(hsv, images, strict=True)
            ]
        )
    )
    sta = pick(hsv[0][static & (colour.mask_hsv(hsv[0]) > 0)])
    if len(mov) < 50 or len(sta) < 50:
        return colour
    mov_f, sta_f = mov.astype(float), sta.astype(float)
    best, best_score = colour, -np.inf
    if colour.achromatic:
        halfwidths = [colour.hue_halfwidth]
        centre = colour.hue_centre
    else:
        centre = circular_mean_hue(mov_f[:, 0], weights=mov_f[:, 1])
        halfwidths = list(np.linspace(4.0, max(colour.hue_halfwidth, 4.0), 6))
    for halfwidth in halfwidths:
        for s_lo in {colour.sat_range[0], *np.percentile(mov_f[:, 1], [5, 15, 30]).tolist()}:
            for v_lo in {colour.val_range[0], *np.percentile(mov_f[:, 2], [5, 15, 30]).tolist()}:
                m = ColourModel(
                    centre, halfwidth, (float(s_lo), colour.sat_range[1]), (float(v_lo), colour.val_range[1])
                )
                score = float(np.mean(m.contains_hsv(mov_f)) - np.mean(m.contains_hsv(sta_f)))
                if score > best_score + 1e-9:
                    best, best_score = m, score
    return best


def _team(colour: ColourModel, images: Sequence[np.ndarray], layout: Layout, source: str) -> Team | None:
    colour = sharpen_colour(colour, images)
    static = static_colour_mask(colour, images)
    idents = _identify_in(colour, images, static, layout)
    if len(idents) < max(1, len(images) // 2):
        return None
    x = np.mean([i.x_direction_px for i in idents], axis=0)
    x /= np.linalg.norm(x)
    return Team(colour, median_hex(colour, images), static, x, len(idents), len(images), source)


def _without(colour: ColourModel, images: Sequence[np.ndarray]) -> list[np.ndarray]:
    """The images with ``colour`` (dilated a little) replaced by the median background.

    Painted with the background, the team no longer moves (black would move with it).
    """
    k = np.ones((7, 7), np.uint8)
    bg = median_background(list(images))
    out = []
    for img in images:
        m = cv2.dilate(colour.mask(img), k) > 0
        im = img.copy()
        im[m] = bg[m]
        out.append(im)
    return out


def find_teams(
    images: Sequence[np.ndarray],
    *,
    team_colour: str | None = None,
    controlled_side: str | None = None,
    layout: Layout = DEFAULT_LAYOUT,
) -> Teams:
    """The controlled team (and the opponent, if found) from frames sampled over a video.

    Parameters
    ----------
    images : F ≥ 3 BGR frames spread over the video (the rods must move between them).
    team_colour : '#rrggbb' of the controlled team, or None to find both teams by motion.
    controlled_side : "left", "right", "top" or "bottom": the image side of the goal our
        team defends. Default: with a given colour, whatever that team defends; else the
        left goal if the rods run up and down the image, the top one otherwise.

    Raises
    ------
    CalibrationError, TableLayoutError
        When no colour's blobs hold the layout, or the given side contradicts the given colour.
    """
    if controlled_side is not None and controlled_side not in SIDES:
        raise ValueError(f"controlled side must be one of {', '.join(SIDES)}, got {controlled_side!r}")
    notes: list[str] = []
    n_need = layout.n_controlled_men
    found: list[Team] = []
    rest: Sequence[np.ndarray] = images
    if team_colour is not None:
        given = _team(ColourModel.from_hex(team_colour), images, layout, "given")
        if given is None:
            raise TableLayoutError(
                f"the blobs of the given team colour {team_colour} do not hold the "
                f"{n_need}-foosmen layout in most frames: is the colour right and the whole table in view?"
            )
        found.append(given)
        rest = _without(given.colour, images)
    for _ in range(2 - len(found)):
        try:
            colour = identify_team_by_motion(rest, expected_count=n_need, need_candidates=False).colour
        except CalibrationError as exc:
            notes.append(f"team search by motion stopped: {exc}")
            break
        team = _team(colour, images, layout, "motion")
        if team is None:
            notes.append("a colour moved as a team but its blobs do not hold the rod layout; ignored")
            break
        found.append(team)
        rest = _without(colour, rest)
    if not found:
        raise TableLayoutError(
            f"no colour in the video moves as {n_need} foosmen in the 1-2-3-5-5-3-2-1 layout: "
            "do the rods move, is the whole table in view? Or give the colour with --team-color #rrggbb"
        )
    if team_colour is not None:
        ours = found[0]
        side = _side_of(ours)
        if controlled_side is not None and controlled_side != side:
            raise ValueError(
                f"the team of colour {team_colour} defends the {side} goal in the image, not the "
                f"{controlled_side} one: drop --controlled-side or give the other team's colour"
            )
    else:
        if controlled_side is None and len(found) == 1:
            controlled_side = _side_of(found[0])
            notes.append(
                f"only one team found: it is the controlled one (defends the {controlled_side} goal)"
            )
        elif controlled_side is None:
            x = found[0].x_direction_px
            controlled_side = "left" if abs(x[0]) >= abs(x[1]) else "top"
            notes.append(f"controlled team: the one defending the {controlled_side} goal (default)")
        v = np.array(SIDES[controlled_side])
        ours = max(found, key=lambda t: float(t.x_direction_px @ v))
        if float(ours.x_direction_px @ v) <= 0.3:
            raise TableLayoutError(
                f"no team found defends the {controlled_side} goal (found {len(found)} team(s), "
                f"defending {', '.join(_side_of(t) for t in found)})"
            )
        side = controlled_side
    others = [t for t in found if t is not ours]
    if not others:
        notes.append("the opponent team was not found: only the controlled team's rods are identified")
    return Teams(ours, others[0] if others else None, side, tuple(notes))


def _side_of(team: Team) -> str:
    return max(SIDES, key=lambda s: float(team.x_direction_px @ np.array(SIDES[s])))
