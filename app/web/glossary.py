"""The dashboard's tooltips: one short definition per term, shown as ``<abbr title>`` in the templates.

``{{ term("valence") }}`` (or ``{{ term("beta", "β") }}`` for other words shown) renders the word with its
definition on hover and focus. The docs site's glossary (docs/glossary.md) explains each term at length;
tests/test_docs_reference.py checks it has every term here.
"""

from __future__ import annotations

from markupsafe import Markup, escape

TERMS = {
    "valence": "Valence: whether a face or a group feels positive (happy), neutral (neutral, surprise) or "
    "negative (sad, fear, disgust, angry): the paper's Table 3.",
    "scene": "Scene: one group the robot met, a span of frames. A scene ends when the biggest face shrinks "
    "between blocks of β frames: the robot has walked on.",
    "beta": "β: frames per block of the scene algorithm. Each block's biggest face is compared with the next "
    "block's; larger β gives fewer, longer scenes (default 10).",
    "fusion": "Fusion: how the faces of one frame make the group's valence: predominant (the most frequent "
    "valence, polar faces counting 1.5x), area (weighted by face size) or mean (mean probabilities).",
    "reliability": "Reliability: how likely a face's reading is right (0-1), from its size, sharpness, the "
    "detector's score and the classifier's confidence. Fusion and smoothing weigh readings by it.",
    "smoothing": "Smoothing: each face track's readings are averaged over time (time constant in seconds), sure "
    "readings weighing more, never across a change of expression. 0 turns it off.",
    "far search": "Far search: when no face of 40 px or more is found, the frame is searched again scaled up "
    "(2x for recordings, 1.5x live), where far faces of 10-20 px become findable.",
    "change penalty": "Change penalty: the evidence a face track needs before its valence switches; the "
    "smoothing restarts at each switch. Higher: fewer, later changes (default 4).",
    "track": "Track: one face followed from frame to frame (a Kalman filter), so its readings can be smoothed "
    "and the people of a scene counted.",
    "key frame": "Key frame: the frame of a scene with its biggest face, drawn with the faces' boxes and emotions.",
}


def term(name: str, text: str | None = None) -> Markup:
    """``name`` (a key of :data:`TERMS`) as an ``<abbr>`` carrying its definition; ``text`` is the word shown."""
    definition = TERMS[name]
    shown = escape(text if text is not None else name)
    return Markup(f'<abbr class="term" title="{escape(definition)}">{shown}</abbr>')
