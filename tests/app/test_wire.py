"""The served dashboard's patch messages (app.wire): the same changes in fewer frames."""

from __future__ import annotations

import numpy as np
import pytest
from bokeh.core.serialization import Serializer
from bokeh.document import Document
from bokeh.models import ColumnDataSource, Range1d
from bokeh.plotting import figure
from bokeh.protocol import Protocol

from app import wire
from app.wire import patch_doc


def _sender():
    """A served document as the page has it: every model synced."""
    doc = Document()
    x = np.linspace(0.0, 1.0, 128)
    src = ColumnDataSource({"xs": [x, x], "ys": [np.sin(x), np.cos(x)], "color": ["a", "b"]},
                           name="src")
    fig = figure(name="fig", x_range=Range1d(0.0, 1.0), y_range=Range1d(-1.0, 1.0))
    fig.multi_line("xs", "ys", color="color", source=src)
    doc.add_root(fig)
    doc.models.flush_synced()
    return doc


def _move(doc) -> list:
    """A slider move's kind of change: new arrays, a range, a text and a model the page
    does not have yet. Returns the document's events."""
    src, fig = doc.get_model_by_name("src"), doc.get_model_by_name("fig")
    x = np.linspace(0.0, 1.0, 128)
    events = []
    doc.on_change(events.append)
    src.data.update({"ys": [np.sin(3 * x).astype(np.float32), np.cos(3 * x)]})
    fig.y_range.update(start=-2.0, end=2.5)
    fig.title.text = "moved"
    fig.extra_y_ranges = {"right": Range1d(0.0, 2.0, name="new-range")}
    return events


def _state(doc) -> dict:
    src, fig = doc.get_model_by_name("src"), doc.get_model_by_name("fig")
    extra = fig.extra_y_ranges.get("right")
    return {"ys": [np.asarray(y) for y in src.data["ys"]],
            "range": (fig.y_range.start, fig.y_range.end), "title": fig.title.text,
            "extra": None if extra is None else (extra.name, extra.start, extra.end)}


@pytest.fixture
def patch_module():
    """Bokeh's patch module, its serializer put back afterwards (a served app's set-up in
    this process may have installed ours already)."""
    original = patch_doc.Serializer
    yield patch_doc
    patch_doc.Serializer = original


def _received(serializer_class) -> tuple[Document, Document, object]:
    """(sender, page, message): the page had the sender's document before the move and
    applied the message of the move."""
    sender = _sender()
    page = Document.from_json(sender.to_json())
    patch_doc.Serializer = serializer_class
    msg = Protocol().create("PATCH-DOC", _move(sender))
    msg.apply_to_document(page)
    return sender, page, msg


def test_a_patch_applies_the_same_changes_in_three_frames(patch_module):
    _, stock_page, stock = _received(Serializer)
    sender, page, ours = _received(wire.PatchSerializer)
    assert len(stock.buffers) == 2  # a binary buffer (two frames) per changed array
    assert len(ours.buffers) == 0  # inline: the header, metadata and content frames
    a, b = _state(stock_page), _state(page)
    assert [y.dtype for y in a["ys"]] == [y.dtype for y in b["ys"]] == [np.float32,
                                                                        np.float64]
    for ya, yb, yc in zip(a["ys"], b["ys"], _state(sender)["ys"], strict=True):
        np.testing.assert_array_equal(yb, yc)
        np.testing.assert_array_equal(ya, yb)
    assert a["range"] == b["range"] == (-2.0, 2.5)
    assert a["title"] == b["title"] == "moved"
    assert a["extra"] == b["extra"] == ("new-range", 0.0, 2.0)
    # the new model went whole and is synced now; the page's models went as references
    assert not sender.models._new_models
    content = ours.content["events"]
    assert sum(str(e).count("'type': 'object'") for e in content) == 1  # the new range only


def test_references_are_formed_only_for_the_models_a_patch_names():
    doc = _sender()
    models = doc.models.synced_references
    serializer = wire.PatchSerializer(references=models)
    assert serializer._references == {}
    fig = doc.get_model_by_name("fig")
    assert serializer.has_ref(fig) and serializer.get_ref(fig) == fig.ref
    assert set(serializer._references) == {id(fig)}
    assert serializer.get_ref(object()) is None and not serializer.has_ref([1, 2])


def test_install_swaps_the_patch_serializer(patch_module):
    patch_doc.Serializer = Serializer
    assert wire.install() is True
    assert patch_doc.Serializer is wire.PatchSerializer
    assert wire.install() is True  # again: no change
    patch_doc.Serializer = object
    assert wire.install() is False  # another Bokeh: left as it is
    assert patch_doc.Serializer is object
