"""benchmarks/detections_by_family.py: per-family detector placement, hand-worked."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

_spec = importlib.util.spec_from_file_location(
    "detections_by_family", Path(__file__).resolve().parents[2] / "benchmarks" / "detections_by_family.py"
)
dbf = importlib.util.module_from_spec(_spec)
sys.modules[_spec.name] = dbf  # dataclasses resolve their module's annotations through sys.modules
_spec.loader.exec_module(dbf)


def _view():
    """A 10 x 20 view: object 1 (kettle) in columns 0-9, object 2 (jar) in columns 10-19, no table."""
    instance = np.ones((10, 20), dtype=np.int64)
    instance[:, 10:] = 2
    keypoints = np.array([[2.0, 2.0], [15.0, 5.0], [8.0, 8.0]])  # kettle label, jar label, invalid kettle label
    valid = np.array([True, True, False])
    object_index = np.array([0, 1, 0])
    return instance, ["kettle", "jar"], keypoints, valid, object_index


def test_counts_detections_near_their_own_objects_labels():
    instance, fams, kp, valid, oi = _view()
    # best first: on the kettle 3 px from its label; on the kettle 1 px from the invalid label only;
    # on the jar 2 px from the jar's label; on the jar but 3 px from the *kettle's* label only
    det = np.array([[5.0, 2.0], [8.0, 9.0], [15.0, 3.0], [10.0, 0.0]])
    c = dbf.FamilyCounts()
    dbf.count_view(c, det, instance, fams, kp, valid, oi, radius=4.0, top=2)
    assert (c.on["kettle"], c.on_near["kettle"]) == (2, 1)
    assert (c.on["jar"], c.on_near["jar"]) == (2, 1)  # the last one is near a label of another object
    assert (c.top_on["kettle"], c.top_near["kettle"], c.top_on["jar"]) == (2, 1, 0)
    assert (c.labels["kettle"], c.labels_found["kettle"]) == (1, 1)  # the invalid label is not counted
    assert (c.labels["jar"], c.labels_found["jar"]) == (1, 1)
    dbf.count_view(c, det[:1], instance, fams, kp, valid, oi, radius=2.0)  # a second view, tighter radius
    assert (c.on["kettle"], c.on_near["kettle"], c.labels_found["jar"], c.labels["jar"]) == (3, 1, 1, 2)
    t = dbf.table(c)
    assert "| kettle | 2 | 50.0 % | 3 | 33.3 % |" in t and "| jar | 2 | 50.0 % | 2 | 50.0 % | 0 | - |" in t


def test_detections_on_the_table_and_views_without_detections():
    instance, fams, kp, valid, oi = _view()
    instance[:, :] = 0
    c = dbf.FamilyCounts()
    dbf.count_view(c, np.array([[2.0, 2.0]]), instance, fams, kp, valid, oi)
    assert sum(c.on.values()) == 0 and c.labels_found["kettle"] == 1  # found by position, on the table
    dbf.count_view(c, np.zeros((0, 2)), instance, fams, kp, valid, oi)
    assert c.labels["kettle"] == 2 and c.labels_found["kettle"] == 1


def test_refuses_inconsistent_inputs():
    instance, fams, kp, valid, oi = _view()
    with pytest.raises(ValueError, match="object_index"):
        dbf.count_view(dbf.FamilyCounts(), np.zeros((0, 2)), instance, fams, kp, valid, oi[:2])
    with pytest.raises(ValueError, match="instance id 2"):
        dbf.count_view(dbf.FamilyCounts(), np.zeros((0, 2)), instance, fams[:1], kp, valid, oi)
