"""Run in a child interpreter by tests/video_helpers.in_gst_child: GStreamer's parser asked about descriptions,
JSON-able data in and out. Imports nothing of pytest (a child starts faster without it)."""

from __future__ import annotations


def _gst():
    from teleop.rt.video_gst import gst

    return gst()


def _elements(pipeline):
    Gst = _gst()
    out, it = [], pipeline.iterate_elements()  # not into autovideosink, whose child is chosen at start
    while (r := it.next())[0] == Gst.IteratorResult.OK:
        out.append(r[1])
    return out


def parsed_factories(text: str) -> list[str]:
    """The factory names of the elements GStreamer makes of a description, sorted, each once."""
    return sorted({e.get_factory().get_name() for e in _elements(_gst().parse_launch(text))})


def parsed_factories_each(texts: list[str]) -> list[list[str]]:
    """parsed_factories of each description, in one interpreter."""
    return [parsed_factories(t) for t in texts]


def parsed_properties(text: str, wanted: dict[str, list[str]]) -> dict[str, list[dict]]:
    """factory -> [{property: value as str}] for each element of those factories in the parsed description."""
    out: dict[str, list[dict]] = {}
    for e in _elements(_gst().parse_launch(text)):
        name = e.get_factory().get_name()
        if name in wanted:
            out.setdefault(name, []).append({p: _text(e.get_property(p)) for p in wanted[name]})
    return out


def _text(value) -> str:
    nicks = getattr(value, "value_nicks", None)
    return "|".join(nicks) if nicks is not None else str(value)


def mixer_xpos(text: str) -> list[int]:
    mix = _gst().parse_launch(text).get_by_name("mix")
    return sorted(pad.get_property("xpos") for pad in mix.sinkpads)
