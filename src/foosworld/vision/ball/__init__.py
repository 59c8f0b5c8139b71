"""The ball in the image (METHOD §5): one module per responsibility.

* :mod:`~foosworld.vision.ball.identify` — the first time, by shape: a uniformly coloured
  disc of the expected size (invariant 8), whose colour is then learned.
* :mod:`~foosworld.vision.ball.measure` — the ball in one image (an ROI or a whole frame)
  by its colour: a whole blob, or a partly hidden ball from its visible outline.
* :mod:`~foosworld.vision.ball.tracker` — afterwards, by colour and position: the ROI to
  grab, the filter, occluded / lost / found.

The colour model itself is :class:`foosworld.vision.colour.ColourModel`. Pixels: OpenCV's
convention, centres of pixels at integer ``(u, v)``, full-frame coordinates unless a name
says otherwise. Colours: OpenCV 8-bit HSV, hue in [0, 180) (wraps at 180), saturation and
value in [0, 255].
"""
