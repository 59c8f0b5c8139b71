"""Offline analysis of a recorded video of any table, with no motors (issue #6, item 5).

Without encoders nothing says where a rod's walls are or when the rods stand at α = 0
and 1 together. What the invariants still give (METHOD §2, §5–6):

* ``video``  — frames from a file (or memory), pass after pass; clear errors.
* ``teams``  — the team colours by motion, kept only if their blobs form the
  1-2-3-5-5-3-2-1 layout; which team is "ours" from the goal it defends.
* ``walls``  — every rod's extreme positions over the video stand in for the L and R
  images of encoder calibration (rods slide wall to wall, invariant 5), checked by the
  invariant that every rod's first foosman at its wall lies on one line (Y = 0).
* ``track``  — the pipeline: λ → teams → foosmen per frame → virtual L/R → ratios, d_l,
  f (if observable), pose → ball identification and tracking → table coordinates.
* ``annotate`` — the annotated output frames.
"""
